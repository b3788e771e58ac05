/* The image's entry after start-up: the application owns everything else. */
#include "agv/app.h"

int main(void)
{
    return agv_app_main();
}
