#!/usr/bin/python3
"""The EDS files of docs/canopen/ against CiA 306 and against the firmware.

No CANopen tool can be installed here, so this is an independent EDS
checker written from CiA 306 (DS 306 v1.3 rules as summarised in
docs/canopen.md): the INI syntax, the required sections and keys with their
value syntax, the object lists (SupportedObjects counts, numbering, the
index ranges of mandatory / optional / manufacturer objects), every object
and sub-object section (ObjectType, DataType and AccessType codes,
DefaultValue syntax and range, PDOMapping flags, SubNumber, sub-index 0),
DeviceInfo against the identity object, and the default PDO mappings
against the objects they map.

Then the firmware's dictionary (od_cli, from the C tables) and each EDS
must describe the same sub-objects, in both directions, with the same
object type, data type, access, PDO mapping, default and limits.

The last line is 'N passed, M failed'.
"""
import argparse
import json
import os
import re
import subprocess
import sys

TYPE_RANGES = {  # DataType code: (name, low, high, bits)
    0x0001: ("BOOLEAN", 0, 1, 1),
    0x0002: ("INTEGER8", -0x80, 0x7F, 8),
    0x0003: ("INTEGER16", -0x8000, 0x7FFF, 16),
    0x0004: ("INTEGER32", -0x80000000, 0x7FFFFFFF, 32),
    0x0005: ("UNSIGNED8", 0, 0xFF, 8),
    0x0006: ("UNSIGNED16", 0, 0xFFFF, 16),
    0x0007: ("UNSIGNED32", 0, 0xFFFFFFFF, 32),
    0x0008: ("REAL32", None, None, 32),
    0x0009: ("VISIBLE_STRING", None, None, None),
}
ACCESS = {"ro", "wo", "rw", "rwr", "rww", "const"}
READABLE = {"ro", "rw", "rwr", "rww", "const"}
WRITABLE = {"wo", "rw", "rwr", "rww"}
FILEINFO_KEYS = ["FileName", "FileVersion", "FileRevision", "EDSVersion", "Description",
                 "CreationTime", "CreationDate", "CreatedBy", "ModificationTime",
                 "ModificationDate", "ModifiedBy"]
DEVICEINFO_KEYS = ["VendorName", "VendorNumber", "ProductName", "ProductNumber", "RevisionNumber",
                   "OrderCode", "BaudRate_10", "BaudRate_20", "BaudRate_50", "BaudRate_125",
                   "BaudRate_250", "BaudRate_500", "BaudRate_800", "BaudRate_1000",
                   "SimpleBootUpMaster", "SimpleBootUpSlave", "Granularity",
                   "DynamicChannelsSupported", "GroupMessaging", "NrOfRXPDO", "NrOfTXPDO",
                   "LSS_Supported"]
VAR_KEYS = ["ParameterName", "ObjectType", "DataType", "AccessType", "DefaultValue", "PDOMapping"]
SECTION_RE = re.compile(r"^\[([^\]]+)\]$")
OBJ_RE = re.compile(r"^[0-9A-F]{4}$")
SUB_RE = re.compile(r"^([0-9A-F]{4})sub([0-9A-F]{1,2})$")
NUM_RE = re.compile(r"^(0x[0-9A-Fa-f]+|-?[0-9]+)$")


class EdsError(Exception):
    pass


def parse_ini(path):
    """Strict INI: [section] headers, key=value lines, ';' comments. No
    duplicate section or key, nothing outside a section."""
    sections, current = {}, None
    with open(path, encoding="ascii") as f:
        for n, raw in enumerate(f, 1):
            line = raw.rstrip("\r\n")
            if line.strip() == "" or line.lstrip().startswith(";"):
                continue
            m = SECTION_RE.match(line)
            if m:
                name = m.group(1)
                if name.upper() in (s.upper() for s in sections):
                    raise EdsError("%s:%d: duplicate section [%s]" % (path, n, name))
                current = sections.setdefault(name, {})
                continue
            if current is None or "=" not in line:
                raise EdsError("%s:%d: not a key=value line inside a section: %r" % (path, n, line))
            key, value = line.split("=", 1)
            if key != key.strip() or key == "":
                raise EdsError("%s:%d: bad key %r" % (path, n, key))
            if key in current:
                raise EdsError("%s:%d: duplicate key %s" % (path, n, key))
            current[key] = value
    return sections


def number(text, what):
    if not NUM_RE.match(text):
        raise EdsError("%s: %r is not a number (decimal or 0x hex)" % (what, text))
    return int(text, 16) if text.lower().startswith("0x") else int(text, 10)


def default_value(text, dtype, what):
    """(value, nodeid) of a DefaultValue: a number, $NODEID+number or
    number+$NODEID (CiA 306), or a string for VISIBLE_STRING."""
    if dtype == 0x0009:
        return text, False
    nodeid = False
    if "$NODEID" in text:
        parts = [p.strip() for p in text.split("+")]
        if len(parts) != 2 or parts.count("$NODEID") != 1:
            raise EdsError("%s: bad $NODEID expression %r" % (what, text))
        text = parts[1] if parts[0] == "$NODEID" else parts[0]
        nodeid = True
    value = number(text, what)
    _, low, high, _ = TYPE_RANGES[dtype]
    # A $NODEID default must stay in range for node-ids up to 127.
    top = value + (127 if nodeid else 0)
    if low is not None and not (low <= value and top <= high):
        raise EdsError("%s: default %r outside %s" % (what, text, TYPE_RANGES[dtype][0]))
    return value, nodeid


def check_keys(sec, keys, what):
    for k in keys:
        if k not in sec:
            raise EdsError("%s: missing %s" % (what, k))


def check_fileinfo(eds, path):
    fi = eds.get("FileInfo")
    if fi is None:
        raise EdsError("no [FileInfo]")
    check_keys(fi, FILEINFO_KEYS, "[FileInfo]")
    if fi["FileName"] != os.path.basename(path):
        raise EdsError("FileName %s is not the file's name" % fi["FileName"])
    if fi["EDSVersion"] not in ("4.0", "4"):
        raise EdsError("EDSVersion %s (want 4.0)" % fi["EDSVersion"])
    for k in ("FileVersion", "FileRevision"):
        if not 0 <= number(fi[k], k) <= 255:
            raise EdsError("%s out of 0..255" % k)
    for k in ("CreationTime", "ModificationTime"):
        if not re.match(r"^(0[0-9]|1[0-2]):[0-5][0-9](AM|PM)$", fi[k]):
            raise EdsError("%s %r is not hh:mm(AM|PM)" % (k, fi[k]))
    for k in ("CreationDate", "ModificationDate"):
        if not re.match(r"^(0[1-9]|1[0-2])-(0[1-9]|[12][0-9]|3[01])-[0-9]{4}$", fi[k]):
            raise EdsError("%s %r is not mm-dd-yyyy" % (k, fi[k]))
    if len(fi["Description"]) > 243:
        raise EdsError("Description longer than 243 characters")


def check_lists(eds):
    """The three object lists: counts, numbering, index ranges; every
    object section listed exactly once."""
    listed = {}
    ranges = {"MandatoryObjects": lambda i: i in (0x1000, 0x1001, 0x1018),
              "OptionalObjects": lambda i: (0x1000 <= i <= 0x1FFF and i not in (0x1000, 0x1001, 0x1018))
              or 0x6000 <= i <= 0xFFFF,
              "ManufacturerObjects": lambda i: 0x2000 <= i <= 0x5FFF}
    for name, ok in ranges.items():
        sec = eds.get(name)
        if sec is None:
            raise EdsError("no [%s]" % name)
        n = number(sec.get("SupportedObjects", "x"), name + " SupportedObjects")
        keys = set(sec) - {"SupportedObjects"}
        if keys != {str(k) for k in range(1, n + 1)}:
            raise EdsError("[%s]: entries %s, want 1..%d" % (name, sorted(keys), n))
        for k in range(1, n + 1):
            v = sec[str(k)]
            if not re.match(r"^0x[0-9A-Fa-f]{4}$", v):
                raise EdsError("[%s] %d=%s is not 0xIIII" % (name, k, v))
            i = int(v, 16)
            if not ok(i):
                raise EdsError("[%s] lists 0x%04X, outside its range" % (name, i))
            if i in listed:
                raise EdsError("0x%04X listed twice" % i)
            listed[i] = name
    if set(listed) & {0x1000, 0x1001, 0x1018} != {0x1000, 0x1001, 0x1018}:
        raise EdsError("a mandatory object (0x1000, 0x1001, 0x1018) is missing")
    objects = {int(s, 16) for s in eds if OBJ_RE.match(s)}
    if objects != set(listed):
        raise EdsError("object sections %s not listed, listed %s without a section"
                       % (sorted(hex(i) for i in objects - set(listed)),
                          sorted(hex(i) for i in set(listed) - objects)))
    stray = [s for s in eds if SUB_RE.match(s) and int(SUB_RE.match(s).group(1), 16) not in objects]
    known = {"FileInfo", "DeviceInfo", "DummyUsage", "Comments", "MandatoryObjects",
             "OptionalObjects", "ManufacturerObjects"}
    unknown = [s for s in eds if s not in known and not OBJ_RE.match(s) and not SUB_RE.match(s)]
    if stray or unknown:
        raise EdsError("sections without an object: %s %s" % (stray, unknown))
    return sorted(objects)


def var_entry(sec, what):
    check_keys(sec, VAR_KEYS, what)
    if sec["ObjectType"].lower() not in ("0x7", "7"):
        raise EdsError("%s: ObjectType %s (a sub-object or VAR is 0x7)" % (what, sec["ObjectType"]))
    if not re.match(r"^0x[0-9A-Fa-f]{4}$", sec["DataType"]):
        raise EdsError("%s: DataType %s is not 0xNNNN" % (what, sec["DataType"]))
    dtype = int(sec["DataType"], 16)
    if dtype not in TYPE_RANGES:
        raise EdsError("%s: unknown DataType %s" % (what, sec["DataType"]))
    access = sec["AccessType"]
    if access not in ACCESS:
        raise EdsError("%s: AccessType %s" % (what, access))
    if sec["PDOMapping"] not in ("0", "1"):
        raise EdsError("%s: PDOMapping %s (0 or 1)" % (what, sec["PDOMapping"]))
    if not sec["ParameterName"] or len(sec["ParameterName"]) > 241:
        raise EdsError("%s: ParameterName empty or longer than 241" % what)
    value, nodeid = default_value(sec["DefaultValue"], dtype, what + " DefaultValue")
    entry = {"type": dtype, "access": access, "pdo": sec["PDOMapping"] == "1",
             "default": value, "nodeid": nodeid}
    if "LowLimit" in sec or "HighLimit" in sec:
        check_keys(sec, ["LowLimit", "HighLimit"], what)
        low, high = number(sec["LowLimit"], what), number(sec["HighLimit"], what)
        if not low <= value <= high:
            raise EdsError("%s: default %d outside LowLimit..HighLimit" % (what, value))
        entry["limits"] = [low, high]
    if entry["pdo"] and dtype == 0x0009:
        raise EdsError("%s: a string cannot be mapped" % what)
    return entry


def check_objects(eds, objects):
    """Every object's sections. Returns {(index, sub): entry}."""
    entries = {}
    for i in objects:
        sec = eds["%04X" % i]
        what = "[%04X]" % i
        check_keys(sec, ["ParameterName", "ObjectType"], what)
        ot = number(sec["ObjectType"], what + " ObjectType")
        subs = sorted(int(SUB_RE.match(s).group(2), 16) for s in eds
                      if SUB_RE.match(s) and int(SUB_RE.match(s).group(1), 16) == i)
        if ot == 0x7:
            if subs or "SubNumber" in sec:
                raise EdsError("%s: a VAR has no sub-objects" % what)
            e = var_entry(sec, what)
            e["otype"] = 7
            entries[(i, 0)] = e
            continue
        if ot not in (0x8, 0x9):
            raise EdsError("%s: ObjectType 0x%X" % (what, ot))
        if number(sec.get("SubNumber", "x"), what + " SubNumber") != len(subs):
            raise EdsError("%s: SubNumber %s but %d sub-objects" % (what, sec.get("SubNumber"), len(subs)))
        if not subs or subs[0] != 0:
            raise EdsError("%s: no sub-index 0" % what)
        for s in subs:
            e = var_entry(eds["%04Xsub%X" % (i, s)], "[%04Xsub%X]" % (i, s))
            e["otype"] = ot
            entries[(i, s)] = e
        sub0 = entries[(i, 0)]
        if sub0["type"] != 0x0005:
            raise EdsError("%s: sub-index 0 is not UNSIGNED8" % what)
        counts = i == 0x1003 or 0x1600 <= i <= 0x17FF or 0x1A00 <= i <= 0x1BFF
        if not counts and sub0["default"] != subs[-1]:
            raise EdsError("%s: sub-index 0 is %s, the highest sub-index is %d"
                           % (what, sub0["default"], subs[-1]))
        if ot == 0x8 and len({entries[(i, s)]["type"] for s in subs[1:]}) > 1:
            raise EdsError("%s: an ARRAY's sub-objects share one data type" % what)
    return entries


def check_deviceinfo(eds, entries):
    di = eds.get("DeviceInfo")
    if di is None:
        raise EdsError("no [DeviceInfo]")
    check_keys(di, DEVICEINFO_KEYS, "[DeviceInfo]")
    for k in DEVICEINFO_KEYS:
        if k.startswith("BaudRate_") or k in ("SimpleBootUpMaster", "SimpleBootUpSlave",
                                              "DynamicChannelsSupported", "GroupMessaging",
                                              "LSS_Supported"):
            if di[k] not in ("0", "1"):
                raise EdsError("[DeviceInfo] %s=%s (0 or 1)" % (k, di[k]))
    if not 0 <= number(di["Granularity"], "Granularity") <= 64:
        raise EdsError("Granularity out of 0..64")
    for key, sub in (("VendorNumber", 1), ("ProductNumber", 2), ("RevisionNumber", 3)):
        if number(di[key], key) != entries[(0x1018, sub)]["default"]:
            raise EdsError("%s differs from 0x1018 sub%d" % (key, sub))
    rx = len({i for i, _ in entries if 0x1400 <= i <= 0x15FF})
    tx = len({i for i, _ in entries if 0x1800 <= i <= 0x19FF})
    if number(di["NrOfRXPDO"], "NrOfRXPDO") != rx or number(di["NrOfTXPDO"], "NrOfTXPDO") != tx:
        raise EdsError("NrOfRXPDO/NrOfTXPDO %s/%s, the file has %d/%d"
                       % (di["NrOfRXPDO"], di["NrOfTXPDO"], rx, tx))
    dummies = eds.get("DummyUsage", {})
    for k, v in dummies.items():
        if not re.match(r"^Dummy000[1-7]$", k) or v not in ("0", "1"):
            raise EdsError("[DummyUsage] %s=%s" % (k, v))
    return {int(k[5:], 16) for k, v in dummies.items() if v == "1"}


def check_pdos(entries, dummies):
    """Default communication and mapping parameters of every PDO."""
    for base_c, base_m, rx, fc in ((0x1400, 0x1600, True, 0x200), (0x1800, 0x1A00, False, 0x180)):
        for p in range(512):
            if (base_c + p, 1) not in entries:
                break
            if (base_m + p, 0) not in entries:
                raise EdsError("PDO 0x%04X without mapping 0x%04X" % (base_c + p, base_m + p))
            cob = entries[(base_c + p, 1)]
            if p < 4 and not (cob["nodeid"] and cob["default"] & 0x7FF == fc + 0x100 * p):
                raise EdsError("0x%04X sub1: not the pre-defined $NODEID+0x%X" % (base_c + p, fc + 0x100 * p))
            n = entries[(base_m + p, 0)]["default"]
            bits = 0
            for s in range(1, n + 1):
                word = entries[(base_m + p, s)]["default"]
                index, sub, length = word >> 16, (word >> 8) & 0xFF, word & 0xFF
                bits += length
                if index in dummies and sub == 0 and rx:
                    if TYPE_RANGES[index][3] != length:
                        raise EdsError("0x%04X sub%d: dummy length" % (base_m + p, s))
                    continue
                target = entries.get((index, sub))
                if target is None or not target["pdo"]:
                    raise EdsError("0x%04X sub%d maps 0x%04X sub%d: missing or not mappable"
                                   % (base_m + p, s, index, sub))
                if TYPE_RANGES[target["type"]][3] != length:
                    raise EdsError("0x%04X sub%d: length %d for a %s" % (base_m + p, s, length,
                                                                     TYPE_RANGES[target["type"]][0]))
                if target["access"] not in (WRITABLE if rx else READABLE):
                    raise EdsError("0x%04X sub%d: 0x%04X cannot go in that direction" % (base_m + p, s, index))
            if bits > 64:
                raise EdsError("0x%04X: %d bits mapped" % (base_m + p, bits))


def check_eds(path):
    eds = parse_ini(path)
    check_fileinfo(eds, path)
    objects = check_lists(eds)
    entries = check_objects(eds, objects)
    dummies = check_deviceinfo(eds, entries)
    check_pdos(entries, dummies)
    if "Comments" in eds:
        c = eds["Comments"]
        n = number(c.get("Lines", "x"), "Comments Lines")
        if set(c) != {"Lines"} | {"Line%d" % k for k in range(1, n + 1)}:
            raise EdsError("[Comments]: Lines=%d but keys %s" % (n, sorted(c)))
    return entries


def compare(entries, firmware, kind):
    """Both directions: every EDS sub-object in the firmware, and back."""
    fw = {(e["index"], e["sub"]): e for e in firmware}
    problems = []
    for key in sorted(set(entries) - set(fw)):
        problems.append("0x%04X sub%d in the EDS, not in the firmware" % key)
    for key in sorted(set(fw) - set(entries)):
        problems.append("0x%04X sub%d in the firmware, not in the EDS" % key)
    for key in sorted(set(fw) & set(entries)):
        a, b = entries[key], fw[key]
        for field in ("otype", "type", "access", "pdo", "default", "nodeid"):
            if a[field] != b[field]:
                problems.append("0x%04X sub%d %s: EDS %r, firmware %r" % (key + (field, a[field], b[field])))
        if a.get("limits") != b.get("limits"):
            problems.append("0x%04X sub%d limits: EDS %r, firmware %r" % (key + (a.get("limits"), b.get("limits"))))
    if problems:
        raise EdsError("%s: %d differences:\n    %s" % (kind, len(problems), "\n    ".join(problems)))


def self_test():
    """The checker must fail on broken files (it can fail)."""
    import tempfile
    good = open(ARGS.files[0], encoding="ascii").read()
    breakers = [
        ("SupportedObjects=3\n1=0x1000", "SupportedObjects=4\n1=0x1000"),
        ("DataType=0x0007", "DataType=0x0017"),
        ("AccessType=rw", "AccessType=rx"),
        ("PDOMapping=1", "PDOMapping=2"),
        ("[1018]\nParameterName=Identity object\nObjectType=0x9\nSubNumber=5",
         "[1018]\nParameterName=Identity object\nObjectType=0x9\nSubNumber=4"),
        ("DefaultValue=$NODEID+0x80", "DefaultValue=$NODEID+0x80+1"),
        ("NrOfRXPDO=4", "NrOfRXPDO=3"),
        ("CreationDate=06-01-2025", "CreationDate=2025-06-01"),
    ]
    for old, new in breakers:
        assert old in good, old
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, os.path.basename(ARGS.files[0]))
            open(path, "w").write(good.replace(old, new, 1))
            try:
                check_eds(path)
            except EdsError:
                continue
            raise AssertionError("the checker accepted a broken file (%r -> %r)" % (old, new))


def main():
    global ARGS
    ap = argparse.ArgumentParser()
    ap.add_argument("--od-cli", required=True)
    ap.add_argument("files", nargs="+")
    ARGS = ap.parse_args()
    firmware = json.loads(subprocess.run([ARGS.od_cli], check=True, capture_output=True, text=True).stdout)
    passed = failed = 0
    checks = [("checker rejects broken files", self_test)]
    for path in ARGS.files:
        kind = os.path.basename(path).split(".")[0]
        checks.append(("%s: CiA 306" % os.path.basename(path), lambda p=path: check_eds(p)))
        checks.append(("%s: same objects as the firmware" % os.path.basename(path),
                       lambda p=path, k=kind: compare(check_eds(p), firmware[k], k)))
    for name, fn in checks:
        try:
            fn()
            passed += 1
            print("PASS %s" % name)
        except (EdsError, AssertionError, KeyError) as e:
            failed += 1
            print("FAIL %s: %s" % (name, e))
    print("canopen eds: %d passed, %d failed" % (passed, failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
