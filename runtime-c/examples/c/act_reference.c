/* Embedding the d3rq runtime from C: load a policy, act on observations, check the actions.
 *
 *   act_reference MODEL.onnx OBS.u8 COUNT EXPECTED.f32 [TOLERANCE]
 *
 * OBS.u8 holds COUNT uint8 observations (C order, the model's input shape without the
 * batch dimension); EXPECTED.f32 the COUNT reference actions (float32 little-endian).
 * Float models get the bytes as floats. Prints the worst difference; exits 0 when every
 * action is within TOLERANCE (default 1e-5), 1 otherwise, 2 on a usage or runtime error.
 * Also checks that errors are reported: a missing file and a wrong observation size. */
#include "d3rq_runtime.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static unsigned char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *buf = malloc((size_t)n);
    if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) { free(buf); buf = NULL; }
    fclose(f);
    *len = (size_t)n;
    return buf;
}

int main(int argc, char **argv) {
    if (argc < 5) {
        fprintf(stderr, "usage: %s MODEL OBS COUNT EXPECTED [TOLERANCE]\n", argv[0]);
        return 2;
    }
    size_t count = (size_t)strtoul(argv[3], NULL, 10);
    float tol = argc > 5 ? strtof(argv[5], NULL) : 1e-5f;

    /* Errors come back as NULL / -1 with a message, never as a crash. */
    if (d3rq_policy_load("/nonexistent/policy.onnx", NULL) != NULL || strlen(d3rq_last_error()) == 0) {
        fprintf(stderr, "loading a missing file did not fail with a message\n");
        return 2;
    }

    D3rqPolicy *policy = d3rq_policy_load(argv[1], NULL);
    if (!policy) {
        fprintf(stderr, "load failed: %s\n", d3rq_last_error());
        return 2;
    }
    size_t obs_len = d3rq_policy_obs_len(policy);
    size_t act_dim = d3rq_policy_action_dim(policy);
    int is_u8 = d3rq_policy_input_is_u8(policy);
    printf("%s: %s\n", argv[1], d3rq_policy_describe(policy));

    size_t obs_bytes, exp_bytes;
    unsigned char *obs = read_file(argv[2], &obs_bytes);
    float *expected = (float *)read_file(argv[4], &exp_bytes);
    if (!obs || !expected || obs_bytes < count * obs_len || exp_bytes < count * act_dim * sizeof(float)) {
        fprintf(stderr, "cannot read %zu observations / expected actions\n", count);
        return 2;
    }

    float *action = malloc(act_dim * sizeof(float));
    float *floats = malloc(obs_len * sizeof(float));
    if (d3rq_policy_act_u8(policy, obs, obs_len - 1, action, act_dim) != D3RQ_ERROR ||
        strstr(d3rq_last_error(), "elements") == NULL) {
        fprintf(stderr, "a short observation was not refused: %s\n", d3rq_last_error());
        return 2;
    }

    if (d3rq_policy_act_f32(policy, floats, obs_len, NULL, act_dim) != D3RQ_ERROR ||
        strstr(d3rq_last_error(), "action is NULL") == NULL) {
        fprintf(stderr, "a NULL action buffer was not named: %s\n", d3rq_last_error());
        return 2;
    }

    /* A model declaring a huge input is refused with an error, not an abort of this process. */
    const char *huge = getenv("D3RQ_TEST_HUGE_MODEL");
    if (huge && (d3rq_policy_load(huge, NULL) != NULL || strstr(d3rq_last_error(), "limit") == NULL)) {
        fprintf(stderr, "a huge declared input was not refused: %s\n", d3rq_last_error());
        return 2;
    }

    double worst = 0.0;
    for (size_t i = 0; i < count; i++) {
        const unsigned char *o = obs + i * obs_len;
        int rc;
        if (is_u8) {
            rc = d3rq_policy_act_u8(policy, o, obs_len, action, act_dim);
        } else {
            for (size_t k = 0; k < obs_len; k++) floats[k] = (float)o[k];
            rc = d3rq_policy_act_f32(policy, floats, obs_len, action, act_dim);
        }
        if (rc != D3RQ_OK) {
            fprintf(stderr, "act failed: %s\n", d3rq_last_error());
            return 2;
        }
        for (size_t a = 0; a < act_dim; a++) {
            double d = fabs((double)action[a] - (double)expected[i * act_dim + a]);
            if (d > worst) worst = d;
        }
    }
    printf("%zu observations, %zu actions each, max abs difference %.3g\n", count, act_dim, worst);
    d3rq_policy_free(policy);
    free(obs); free(expected); free(action); free(floats);
    return worst <= tol ? 0 : 1;
}
