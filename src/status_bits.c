/* Names and meanings of the status bits (see agv/status_bits.h). */
#include "agv/status_bits.h"

#include <stddef.h>

typedef struct {
    const char *name;
    const char *text;
} status_entry_t;

#define ENTRY(bit, NAME, text) [bit] = {#NAME, text},
static const status_entry_t k_faults[] = {AGV_FAULT_TABLE(ENTRY)};
static const status_entry_t k_warnings[] = {AGV_WARNING_TABLE(ENTRY)};
static const status_entry_t k_limits[] = {AGV_LIMIT_TABLE(ENTRY)};
static const status_entry_t k_states[] = {AGV_STATE_TABLE(ENTRY)};
static const status_entry_t k_bus_states[] = {AGV_BUS_STATE_TABLE(ENTRY)};
#undef ENTRY

#define N_OF(a) (sizeof(a) / sizeof((a)[0]))

static const status_entry_t *entry(agv_status_field_t field, unsigned index)
{
    const status_entry_t *table = NULL;
    size_t n = 0;
    switch (field) {
    case AGV_STATUS_FAULT:
        table = k_faults;
        n = N_OF(k_faults);
        break;
    case AGV_STATUS_WARNING:
        table = k_warnings;
        n = N_OF(k_warnings);
        break;
    case AGV_STATUS_LIMIT:
        table = k_limits;
        n = N_OF(k_limits);
        break;
    case AGV_STATUS_STATE:
        table = k_states;
        n = N_OF(k_states);
        break;
    case AGV_STATUS_BUS_STATE:
        table = k_bus_states;
        n = N_OF(k_bus_states);
        break;
    default:
        break;
    }
    /* Tables may have gaps (a retired bit): those entries are all NULL. */
    return table != NULL && index < n && table[index].name != NULL ? &table[index] : NULL;
}

const char *agv_status_name(agv_status_field_t field, unsigned index)
{
    const status_entry_t *e = entry(field, index);
    return e != NULL ? e->name : NULL;
}

const char *agv_status_text(agv_status_field_t field, unsigned index)
{
    const status_entry_t *e = entry(field, index);
    return e != NULL ? e->text : NULL;
}
