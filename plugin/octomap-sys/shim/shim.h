/* A small C interface over octomap::OcTree, so that bindgen never parses
 * OctoMap's C++ templates. Every function catches every C++ exception and
 * reports it through `err` (when not NULL): `err->code` is 0 on success. */
#ifndef STAIRWAY_OCTOMAP_SHIM_H
#define STAIRWAY_OCTOMAP_SHIM_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct stw_octree stw_octree;

typedef struct stw_error {
    int code;
    char message[256];
} stw_error;

typedef struct stw_leaf {
    double x, y, z;
    double size;
    float log_odds;
    uint32_t depth;
} stw_leaf;

typedef struct stw_params {
    double prob_hit;
    double prob_miss;
    double clamp_min;
    double clamp_max;
    double occupancy_threshold;
} stw_params;

stw_octree *stw_octree_new(double resolution, stw_error *err);
void stw_octree_free(stw_octree *tree);
stw_octree *stw_octree_clone(const stw_octree *tree, stw_error *err);

int stw_octree_set_params(stw_octree *tree, const stw_params *params, stw_error *err);
int stw_octree_get_params(const stw_octree *tree, stw_params *params, stw_error *err);
double stw_octree_resolution(const stw_octree *tree);

/* Ray-casts `n` points (x, y, z interleaved) from `origin`; points past
 * `max_range` (when > 0) clear space up to it and mark nothing. */
int stw_octree_insert_cloud(stw_octree *tree, const double *xyz, size_t n, const double origin[3],
                            double max_range, int discretize, stw_error *err);
/* Integrates one hit (occupied != 0) or miss at a point. */
int stw_octree_update_node(stw_octree *tree, const double point[3], int occupied, stw_error *err);
/* 0: unknown, 1: free, 2: occupied; the occupancy probability into `probability`. */
int stw_octree_query(const stw_octree *tree, const double point[3], double *probability, stw_error *err);

size_t stw_octree_leaf_count(const stw_octree *tree);
size_t stw_octree_memory_bytes(const stw_octree *tree);
/* The metric bounding box of all known nodes; 0 when the tree is empty. */
int stw_octree_extent(const stw_octree *tree, double min[3], double max[3], stw_error *err);
/* Copies up to `capacity` leaves into `out`; returns the number of leaves. */
size_t stw_octree_leaves(const stw_octree *tree, stw_leaf *out, size_t capacity, stw_error *err);
/* The number of nodes, inner and leaf: at least the number of leaves. */
size_t stw_octree_node_count(const stw_octree *tree);
/* In one walk over the leaves: copies up to `capacity` of those that reach
 * into any of the `n_bands` height bands (`bands` holds lo, hi pairs [m]:
 * a leaf reaches into one when z + size / 2 >= lo and z - size / 2 <= hi)
 * into `out`, their number into `count`, and the box holding every leaf
 * (each leaf's centre -/+ size / 2) into `min` and `max`. Returns 1, 0 for
 * an empty tree, -1 on error. */
int stw_octree_leaves_in_bands(const stw_octree *tree, const double *bands, size_t n_bands, stw_leaf *out,
                               size_t capacity, size_t *count, double min[3], double max[3], stw_error *err);
void stw_octree_prune(stw_octree *tree);
int stw_octree_equal(const stw_octree *a, const stw_octree *b);

/* .bt (maximum-likelihood, written without pruning or changing the tree)
 * and .ot (full probabilities), to and from files and memory. OctoMap's
 * readers trust their input: the Rust side checks a stream before it
 * passes it to a *_bytes reader, and reads files only through those. */
int stw_octree_write_bt(const stw_octree *tree, const char *path, stw_error *err);
int stw_octree_write_ot(const stw_octree *tree, const char *path, stw_error *err);
/* Serialises as .bt into a buffer freed with stw_buffer_free. */
uint8_t *stw_octree_bt_bytes(const stw_octree *tree, size_t *len, stw_error *err);
stw_octree *stw_octree_from_bt_bytes(const uint8_t *data, size_t len, stw_error *err);
stw_octree *stw_octree_from_ot_bytes(const uint8_t *data, size_t len, stw_error *err);
void stw_buffer_free(uint8_t *buffer);

#ifdef __cplusplus
}
#endif

#endif
