/*
 * The firmware's CANopen object dictionaries as JSON, for the EDS test
 * (tests/canopen/test_eds.py) and for people: everything comes from the
 * core's tables (agv/canopen_od.h), nothing is restated here.
 *
 *   od_cli                 {"vehicle": [...], "drive": [...]}
 *
 * One entry per concrete sub-object: index, sub, otype, type, access
 * (ro, wo, rw, const), pdo, nodeid (the default is $NODEID + default),
 * default (integer, or the string of a VISIBLE_STRING), limits [low, high]
 * when the value range is restricted, stored (0x1010 saves it).
 */
#include <stdio.h>

#include "agv/canopen_od.h"

static const char *access_name(uint8_t attr)
{
    static const char *const names[] = {"ro", "wo", "rw", "const"};
    return names[attr & AGV_CO_ACCESS_MASK];
}

static void put_string(const char *s)
{
    putchar('"');
    for (; *s != '\0'; s++) {
        if (*s == '"' || *s == '\\') {
            putchar('\\');
        }
        putchar(*s);
    }
    putchar('"');
}

static void dump(agv_co_kind_t kind)
{
    agv_co_od_entry_t e;
    for (size_t k = 0; agv_co_od_entry_at(kind, k, &e); k++) {
        printf("%s\n    {\"index\": %u, \"sub\": %u, \"otype\": %u, \"type\": %u, "
               "\"access\": \"%s\", \"pdo\": %s, \"nodeid\": %s, \"stored\": %s, \"default\": ",
               k == 0 ? "" : ",", e.index, e.sub, e.otype, e.type, access_name(e.attr),
               (e.attr & AGV_CO_PDO) != 0u ? "true" : "false",
               (e.attr & AGV_CO_NODEID) != 0u ? "true" : "false",
               (e.attr & AGV_CO_STORE) != 0u ? "true" : "false");
        const char *str = agv_co_od_string(kind, e.row);
        if (str != NULL) {
            put_string(str);
        } else if (e.type == AGV_CO_INTEGER8 || e.type == AGV_CO_INTEGER16 ||
                   e.type == AGV_CO_INTEGER32) {
            printf("%ld", (long)(int32_t)e.def);
        } else {
            printf("%lu", (unsigned long)e.def);
        }
        if ((e.attr & AGV_CO_LIMITS) != 0u) {
            printf(", \"limits\": [%ld, %lu]", (long)(int32_t)e.low, (unsigned long)e.high);
        }
        putchar('}');
    }
}

int main(void)
{
    printf("{\"vehicle\": [");
    dump(AGV_CO_KIND_VEHICLE);
    printf("\n  ],\n  \"drive\": [");
    dump(AGV_CO_KIND_DRIVE);
    printf("\n  ]\n}\n");
    return 0;
}
