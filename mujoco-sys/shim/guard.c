// See guard.h for why this file exists.
#include "guard.h"

#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static _Thread_local jmp_buf* current_guard = NULL;
static _Thread_local char last_error[1024];

static void on_error(const char* msg) {
  snprintf(last_error, sizeof(last_error), "%s", msg ? msg : "(no message)");
  if (current_guard) {
    longjmp(*current_guard, 1);
  }
  // An error outside any guarded call: MuJoCo's state is unknown and there is
  // no caller to return an error to, so stop loudly rather than continue.
  fprintf(stderr, "d3rq: MuJoCo error outside a guarded call: %s\n", last_error);
  abort();
}

void mjguard_install_handlers(mjguard_warning_fn warning) {
  mju_user_error = on_error;
  mju_user_warning = warning;
}

const char* mjguard_last_error(void) { return last_error; }

// Runs CALL with the guard armed; restores the previous guard either way so
// guarded calls may nest.
#define GUARDED(CALL)                      \
  do {                                     \
    jmp_buf env;                           \
    jmp_buf* volatile saved = current_guard; \
    last_error[0] = '\0';                  \
    if (setjmp(env) != 0) {                \
      current_guard = saved;               \
      return 1;                            \
    }                                      \
    current_guard = &env;                  \
    CALL;                                  \
    current_guard = saved;                 \
    return 0;                              \
  } while (0)

int mjguard_load_xml(const char* filename, const mjVFS* vfs, char* error, int error_sz, mjModel** out) {
  GUARDED(*out = mj_loadXML(filename, vfs, error, error_sz));
}
int mjguard_make_data(const mjModel* m, mjData** out) { GUARDED(*out = mj_makeData(m)); }
int mjguard_copy_model(const mjModel* src, mjModel** out) { GUARDED(*out = mj_copyModel(NULL, src)); }
int mjguard_copy_data(const mjModel* m, const mjData* src, mjData** out) {
  GUARDED(*out = mj_copyData(NULL, m, src));
}
int mjguard_reset_data(const mjModel* m, mjData* d) { GUARDED(mj_resetData(m, d)); }
int mjguard_forward(const mjModel* m, mjData* d) { GUARDED(mj_forward(m, d)); }
int mjguard_step(const mjModel* m, mjData* d) { GUARDED(mj_step(m, d)); }
int mjguard_step1(const mjModel* m, mjData* d) { GUARDED(mj_step1(m, d)); }
int mjguard_step2(const mjModel* m, mjData* d) { GUARDED(mj_step2(m, d)); }
int mjguard_make_context(const mjModel* m, mjrContext* con, int fontscale) {
  GUARDED(mjr_makeContext(m, con, fontscale));
}
int mjguard_make_scene(const mjModel* m, mjvScene* scn, int maxgeom) {
  GUARDED(mjv_makeScene(m, scn, maxgeom));
}
int mjguard_update_scene(const mjModel* m, mjData* d, const mjvOption* opt, mjvCamera* cam,
                      mjvScene* scn) {
  GUARDED(mjv_updateScene(m, d, opt, NULL, cam, mjCAT_ALL, scn));
}
int mjguard_render(mjrRect viewport, mjvScene* scn, const mjrContext* con) {
  GUARDED(mjr_render(viewport, scn, con));
}
int mjguard_read_pixels(unsigned char* rgb, mjrRect viewport, const mjrContext* con) {
  GUARDED(mjr_readPixels(rgb, NULL, viewport, con));
}
int mjguard_set_buffer(int framebuffer, mjrContext* con) { GUARDED(mjr_setBuffer(framebuffer, con)); }
