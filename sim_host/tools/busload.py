#!/usr/bin/python3
"""CAN bus load of a candump -L log, counting every bit of every frame.

  busload.py LOG [--bitrate 500000] [--per-id]
  busload.py --frame ID#DATA [--rate HZ] [--bitrate 500000]
      one frame: its bits, and the load it adds sent at HZ

Each classic 11-bit data frame is laid out bit by bit (SOF, id, RTR, IDE,
r0, DLC, data, CRC-15), bit stuffing is applied exactly as the controller
does (a complementary bit after five equal bits, from SOF to the end of the
CRC), then CRC delimiter, ACK slot and delimiter, 7 EOF bits and 3 bits of
intermission are added. Load = bits on the bus / (duration * bit rate).
"""
import argparse
import collections
import re


def crc15(bits):
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return crc


def frame_bits(can_id, data):
    bits = [0]                                        # SOF
    bits += [(can_id >> (10 - i)) & 1 for i in range(11)]
    bits += [0, 0, 0]                                 # RTR, IDE, r0
    bits += [(len(data) >> (3 - i)) & 1 for i in range(4)]
    for byte in data:
        bits += [(byte >> (7 - i)) & 1 for i in range(8)]
    crc = crc15(bits)
    bits += [(crc >> (14 - i)) & 1 for i in range(15)]
    stuffed = 0
    run_bit, run = None, 0
    for b in bits:
        if b == run_bit:
            run += 1
        else:
            run_bit, run = b, 1
        if run == 5:
            stuffed += 1
            run_bit, run = 1 - b, 1                   # the stuff bit starts a new run
    return len(bits) + stuffed + 1 + 2 + 7 + 3       # + CRC delim, ACK, EOF, IFS


def frame_bits_bounds(dlc):
    """(fewest, most) bits of any classic 11-bit data frame with dlc bytes:
    no stuff bit at all, or one after every four bits after the first of
    SOF..CRC (the worst case: alternating runs of five)."""
    stuffable = 1 + 11 + 3 + 4 + 8 * dlc + 15
    fixed = 1 + 2 + 7 + 3
    return stuffable + fixed, stuffable + fixed + (stuffable - 1) // 4


def parse_frame(text):
    """'0F1#F401...' -> (id, data)."""
    ident, _, data = text.partition("#")
    return int(ident, 16), bytes.fromhex(data)


def one_frame(text, rate_hz, bitrate):
    can_id, data = parse_frame(text)
    n = frame_bits(can_id, data)
    lo, hi = frame_bits_bounds(len(data))
    print("busload: %s is %d bits (any %d-byte frame: %d..%d); at %g Hz %.2f kbit/s = %.2f %% "
          "of %d kbit/s" % (text, n, len(data), lo, hi, rate_hz, n * rate_hz / 1e3,
                            100.0 * n * rate_hz / bitrate, bitrate // 1000))


LINE = re.compile(r"\((\d+\.\d+)\)\s+\S+\s+([0-9A-Fa-f]{3})#([0-9A-Fa-f]*)")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("log", nargs="?")
    ap.add_argument("--bitrate", type=int, default=500000)
    ap.add_argument("--per-id", action="store_true")
    ap.add_argument("--frame", help="ID#DATA: one frame instead of a log")
    ap.add_argument("--rate", type=float, default=50.0, help="Hz, with --frame")
    a = ap.parse_args()
    if a.frame:
        one_frame(a.frame, a.rate, a.bitrate)
        return
    if not a.log:
        ap.error("give a candump -L log or --frame ID#DATA")
    first = last = None
    total = 0
    per_id = collections.Counter()
    frames = 0
    for line in open(a.log):
        m = LINE.search(line)
        if not m:
            continue
        t = float(m.group(1))
        can_id = int(m.group(2), 16)
        data = bytes.fromhex(m.group(3))
        n = frame_bits(can_id, data)
        total += n
        per_id[can_id] += n
        frames += 1
        first = t if first is None else first
        last = t
    if frames < 2:
        print("busload: fewer than two frames in %s" % a.log)
        return
    duration = last - first
    print("busload: %d frames in %.2f s, %.0f frames/s, %.1f kbit/s = %.1f %% of %d kbit/s"
          % (frames, duration, frames / duration, total / duration / 1e3,
             100.0 * total / duration / a.bitrate, a.bitrate // 1000))
    if a.per_id:
        for can_id, bits in sorted(per_id.items()):
            print("  0x%03X: %.2f %%" % (can_id, 100.0 * bits / duration / a.bitrate))


if __name__ == "__main__":
    main()
