/* A control loop taking new policy versions from a loader thread through the C ABI.
 *
 *   swap_versions RUNNING.onnx NEXT.onnx OTHER_CONTRACT.onnx
 *
 * The loop acts with RUNNING (version 1) while a loader thread offers NEXT as version 2;
 * every action after the policy reports version 2 must equal NEXT's own action on the same
 * observation (NEXT loaded alone as a reference). OTHER_CONTRACT (another input size) must
 * be refused with the reason while the loop acts on with version 2. Prints "ok" and exits 0,
 * or prints what went wrong and exits 1. */
#include "d3rq_runtime.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

struct offer {
    const D3rqUpdater *updater;
    const char *path;
    int result;
};

static void *loader(void *arg) {
    struct offer *o = arg;
    /* Loads, checks and warms the version up on this thread, not the control thread. */
    o->result = d3rq_updater_offer_file(o->updater, o->path, 2, 0);
    return NULL;
}

static int fail(const char *what) {
    fprintf(stderr, "%s: %s\n", what, d3rq_last_error());
    return 1;
}

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: %s RUNNING NEXT OTHER_CONTRACT\n", argv[0]);
        return 2;
    }
    D3rqPolicy *running = d3rq_policy_load(argv[1], NULL);
    D3rqPolicy *reference = d3rq_policy_load(argv[2], NULL);
    if (!running || !reference) return fail("load");
    size_t n = d3rq_policy_obs_len(running), dim = d3rq_policy_action_dim(running);
    float *obs = malloc(n * sizeof(float));
    float *action = malloc(dim * sizeof(float));
    float *expected = malloc(dim * sizeof(float));
    for (size_t i = 0; i < n; i++) obs[i] = 0.1f * (float)(i + 1);

    D3rqUpdater *updater = d3rq_policy_updater(running);
    if (!updater) return fail("d3rq_policy_updater");
    if (d3rq_policy_version(running) != 0) return fail("a fresh policy is version 0");

    struct offer o = {updater, argv[2], D3RQ_ERROR};
    pthread_t thread;
    if (pthread_create(&thread, NULL, loader, &o) != 0) return fail("pthread_create");
    /* The control loop: act every 1 ms until the new version is in use. */
    int ticks = 0;
    while (d3rq_policy_version(running) != 2) {
        if (d3rq_policy_act_f32(running, obs, n, action, dim) != D3RQ_OK) return fail("act");
        struct timespec ms = {0, 1000000};
        nanosleep(&ms, NULL);
        if (++ticks > 60000) return fail("version 2 not taken within a minute");
    }
    pthread_join(thread, NULL);
    if (o.result != D3RQ_OK) return fail("offer");
    if (d3rq_updater_running_version(updater) != 2) return fail("the updater's running version");

    /* Every action after the swap is the new version's. */
    if (d3rq_policy_act_f32(reference, obs, n, expected, dim) != D3RQ_OK) return fail("reference act");
    for (int t = 0; t < 10; t++) {
        if (d3rq_policy_act_f32(running, obs, n, action, dim) != D3RQ_OK) return fail("act after the swap");
        for (size_t j = 0; j < dim; j++) {
            if (fabsf(action[j] - expected[j]) > 0) {
                fprintf(stderr, "tick %d after the swap: action %zu is %g, version 2 gives %g\n", t, j,
                        action[j], expected[j]);
                return 1;
            }
        }
    }

    /* Another contract is refused with the reason; the loop acts on with version 2. */
    if (d3rq_updater_offer_file(updater, argv[3], 3, 0) != D3RQ_ERROR) {
        fprintf(stderr, "a version with another input was not refused\n");
        return 1;
    }
    const char *why = d3rq_last_error();
    if (!strstr(why, "policy version 3 refused") || !strstr(why, "its input is")) {
        fprintf(stderr, "refusal message: %s\n", why);
        return 1;
    }
    if (d3rq_policy_act_f32(running, obs, n, action, dim) != D3RQ_OK || d3rq_policy_version(running) != 2)
        return fail("acting on after the refusal");

    d3rq_updater_collect(updater);
    d3rq_updater_free(updater);
    d3rq_policy_free(running);
    d3rq_policy_free(reference);
    free(obs);
    free(action);
    free(expected);
    printf("ok: version 2 taken after %d ticks, version 3 refused: %s\n", ticks, why);
    return 0;
}
