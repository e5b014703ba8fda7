#include "iris/sim/renderer.h"
