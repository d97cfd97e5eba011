// Everything bindgen sees: the MuJoCo 2.2 C API, OSMesa, and our error guard.
#include <mujoco/mujoco.h>
#include <GL/osmesa.h>
#include "shim/guard.h"
