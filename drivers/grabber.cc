#include "iris/drivers/grabber.h"
// Placeholder until the grabber lands.
