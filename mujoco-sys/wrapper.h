// Everything bindgen sees: the MuJoCo 2.2 C API and our error guard. GL (OSMesa or EGL)
// is loaded at run time by the mujoco crate, not bound here.
#include <mujoco/mujoco.h>
#include "shim/guard.h"
