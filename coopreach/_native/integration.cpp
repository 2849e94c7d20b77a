// The engine's Eigen-only sources in one translation unit (a unity build): the steppers
// (stepper.cpp), the adaptive and fixed-step integrators, the wave channel, the sampled-data
// run, the camera pipeline, the generated dynamics' calls (generated.cpp) and the lane runner
// (lanes.cpp).
// Each stays its own file and concept; compiled together they parse Eigen and loop.hpp once
// instead of five times (setup.py, UNITS). None includes Pinocchio.
#include "stepper.cpp"
#include "adaptive.cpp"
#include "integrators.cpp"
#include "wave.cpp"
#include "sampled.cpp"
#include "camera.cpp"
#include "generated.cpp"
#include "lanes.cpp"
