// Guarded MuJoCo calls.
//
// MuJoCo reports fatal errors through mju_error(), which by default prints and
// calls exit(). A user handler that simply returns lets MuJoCo carry on after
// an error it assumes cannot return from, which is undefined behaviour. Rust
// cannot unwind through C frames either, so the handler lives here in C: every
// call that may raise an error is made from C inside setjmp(), and the handler
// longjmp()s back to it with the message stored in a thread-local buffer.
// The frames skipped by longjmp are MuJoCo's own C frames only.
#ifndef MJGUARD_H
#define MJGUARD_H

#include <mujoco/mujoco.h>

typedef void (*mjguard_warning_fn)(const char* msg);

// Install the error handler, and `warning` as MuJoCo's warning handler.
// Idempotent; call before any other MuJoCo function.
void mjguard_install_handlers(mjguard_warning_fn warning);

// The message of the last error raised on this thread (empty if none).
const char* mjguard_last_error(void);

// Each returns 0 on success, 1 if MuJoCo raised an error (see mjguard_last_error).
int mjguard_load_xml(const char* filename, const mjVFS* vfs, char* error, int error_sz, mjModel** out);
int mjguard_make_data(const mjModel* m, mjData** out);
int mjguard_copy_model(const mjModel* src, mjModel** out);
int mjguard_copy_data(const mjModel* m, const mjData* src, mjData** out);
int mjguard_reset_data(const mjModel* m, mjData* d);
int mjguard_forward(const mjModel* m, mjData* d);
int mjguard_step(const mjModel* m, mjData* d);
int mjguard_step1(const mjModel* m, mjData* d);
int mjguard_step2(const mjModel* m, mjData* d);
int mjguard_make_context(const mjModel* m, mjrContext* con, int fontscale);
int mjguard_make_scene(const mjModel* m, mjvScene* scn, int maxgeom);
int mjguard_update_scene(const mjModel* m, mjData* d, const mjvOption* opt,
                      mjvCamera* cam, mjvScene* scn);
int mjguard_render(mjrRect viewport, mjvScene* scn, const mjrContext* con);
int mjguard_read_pixels(unsigned char* rgb, mjrRect viewport, const mjrContext* con);
int mjguard_set_buffer(int framebuffer, mjrContext* con);

#endif
