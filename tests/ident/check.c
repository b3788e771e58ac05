/* The asserted suite (ident.h). */
#include "ident.h"
int check_suite(void) { return 0; }
