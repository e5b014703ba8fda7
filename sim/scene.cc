#include "iris/sim/scene.h"
