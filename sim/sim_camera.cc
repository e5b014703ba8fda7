#include "iris/sim/sim_camera.h"
