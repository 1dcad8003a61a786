// The C shim over octomap::OcTree declared in shim.h.
#include "shim.h"

#include <octomap/OcTree.h>
#include <octomap/AbstractOcTree.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <fstream>
#include <sstream>
#include <string>

struct stw_octree {
    octomap::OcTree tree;
    explicit stw_octree(double resolution) : tree(resolution) {}
    explicit stw_octree(const octomap::OcTree &other) : tree(other) {}
};

namespace {

void set_error(stw_error *err, int code, const char *what) {
    if (err == nullptr) return;
    err->code = code;
    std::snprintf(err->message, sizeof err->message, "%s", what);
}

void clear(stw_error *err) {
    if (err != nullptr) {
        err->code = 0;
        err->message[0] = '\0';
    }
}

template <typename F, typename R>
R guarded(stw_error *err, R on_error, F body) {
    clear(err);
    try {
        return body();
    } catch (const std::exception &e) {
        set_error(err, 1, e.what());
    } catch (...) {
        set_error(err, 1, "unknown C++ exception");
    }
    return on_error;
}

bool finite3(const double p[3]) {
    return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
}

stw_octree *from_stream_bt(std::istream &in, stw_error *err) {
    stw_octree *out = new stw_octree(0.1);
    if (!out->tree.readBinary(in)) {
        delete out;
        set_error(err, 2, "not a readable OctoMap binary (.bt) stream");
        return nullptr;
    }
    return out;
}

// The leaf at `it`, as the C side holds it.
stw_leaf leaf_of(const octomap::OcTree::leaf_iterator &it) {
    return stw_leaf{it.getX(), it.getY(), it.getZ(), it.getSize(), it->getLogOdds(), it.getDepth()};
}

}  // namespace

extern "C" {

stw_octree *stw_octree_new(double resolution, stw_error *err) {
    return guarded(err, static_cast<stw_octree *>(nullptr), [&]() -> stw_octree * {
        if (!(resolution > 0.0) || !std::isfinite(resolution)) {
            set_error(err, 3, "resolution must be a positive number");
            return nullptr;
        }
        return new stw_octree(resolution);
    });
}

void stw_octree_free(stw_octree *tree) {
    try {
        delete tree;
    } catch (...) {
    }
}

stw_octree *stw_octree_clone(const stw_octree *tree, stw_error *err) {
    return guarded(err, static_cast<stw_octree *>(nullptr), [&]() { return new stw_octree(tree->tree); });
}

int stw_octree_set_params(stw_octree *tree, const stw_params *p, stw_error *err) {
    return guarded(err, -1, [&]() {
        tree->tree.setProbHit(p->prob_hit);
        tree->tree.setProbMiss(p->prob_miss);
        tree->tree.setClampingThresMin(p->clamp_min);
        tree->tree.setClampingThresMax(p->clamp_max);
        tree->tree.setOccupancyThres(p->occupancy_threshold);
        return 0;
    });
}

int stw_octree_get_params(const stw_octree *tree, stw_params *p, stw_error *err) {
    return guarded(err, -1, [&]() {
        p->prob_hit = tree->tree.getProbHit();
        p->prob_miss = tree->tree.getProbMiss();
        p->clamp_min = tree->tree.getClampingThresMin();
        p->clamp_max = tree->tree.getClampingThresMax();
        p->occupancy_threshold = tree->tree.getOccupancyThres();
        return 0;
    });
}

double stw_octree_resolution(const stw_octree *tree) { return tree->tree.getResolution(); }

int stw_octree_insert_cloud(stw_octree *tree, const double *xyz, size_t n, const double origin[3],
                            double max_range, int discretize, stw_error *err) {
    return guarded(err, -1, [&]() {
        if (!finite3(origin)) {
            set_error(err, 3, "sensor origin is not finite");
            return -1;
        }
        octomap::Pointcloud cloud;
        cloud.reserve(n);
        for (size_t i = 0; i < n; ++i) {
            const double *p = xyz + 3 * i;
            if (finite3(p)) cloud.push_back(static_cast<float>(p[0]), static_cast<float>(p[1]), static_cast<float>(p[2]));
        }
        octomap::point3d o(static_cast<float>(origin[0]), static_cast<float>(origin[1]), static_cast<float>(origin[2]));
        tree->tree.insertPointCloud(cloud, o, max_range, false, discretize != 0);
        return 0;
    });
}

int stw_octree_update_node(stw_octree *tree, const double p[3], int occupied, stw_error *err) {
    return guarded(err, -1, [&]() {
        if (!finite3(p)) {
            set_error(err, 3, "point is not finite");
            return -1;
        }
        octomap::OcTreeKey key;
        if (!tree->tree.coordToKeyChecked(p[0], p[1], p[2], key)) {
            set_error(err, 3, "point is outside the octree's range");
            return -1;
        }
        tree->tree.updateNode(key, occupied != 0);
        return 0;
    });
}

int stw_octree_query(const stw_octree *tree, const double p[3], double *probability, stw_error *err) {
    return guarded(err, -1, [&]() {
        *probability = 0.5;
        if (!finite3(p)) return 0;
        octomap::OcTreeKey key;
        if (!tree->tree.coordToKeyChecked(p[0], p[1], p[2], key)) return 0;
        const octomap::OcTreeNode *node = tree->tree.search(key);
        if (node == nullptr) return 0;
        *probability = node->getOccupancy();
        return tree->tree.isNodeOccupied(node) ? 2 : 1;
    });
}

size_t stw_octree_leaf_count(const stw_octree *tree) { return tree->tree.getNumLeafNodes(); }

size_t stw_octree_memory_bytes(const stw_octree *tree) { return tree->tree.memoryUsage(); }

int stw_octree_extent(const stw_octree *tree, double mn[3], double mx[3], stw_error *err) {
    return guarded(err, -1, [&]() {
        if (tree->tree.size() == 0) return 0;
        tree->tree.getMetricMin(mn[0], mn[1], mn[2]);
        tree->tree.getMetricMax(mx[0], mx[1], mx[2]);
        return 1;
    });
}

size_t stw_octree_leaves(const stw_octree *tree, stw_leaf *out, size_t capacity, stw_error *err) {
    return guarded(err, static_cast<size_t>(0), [&]() {
        size_t k = 0;
        for (auto it = tree->tree.begin_leafs(), end = tree->tree.end_leafs(); it != end; ++it, ++k) {
            if (k < capacity) out[k] = leaf_of(it);
        }
        return k;
    });
}

size_t stw_octree_node_count(const stw_octree *tree) { return tree->tree.size(); }

int stw_octree_leaves_in_bands(const stw_octree *tree, const double *bands, size_t n_bands, stw_leaf *out,
                               size_t capacity, size_t *count, double mn[3], double mx[3], stw_error *err) {
    return guarded(err, -1, [&]() {
        size_t k = 0;
        bool any = false;
        for (auto it = tree->tree.begin_leafs(), end = tree->tree.end_leafs(); it != end; ++it) {
            // Only the position for every leaf: its node's value is read for those kept.
            const double c[3] = {it.getX(), it.getY(), it.getZ()}, half = it.getSize() / 2.0;
            for (int a = 0; a < 3; a++) {
                mn[a] = any ? std::min(mn[a], c[a] - half) : c[a] - half;
                mx[a] = any ? std::max(mx[a], c[a] + half) : c[a] + half;
            }
            any = true;
            bool inside = false;
            for (size_t b = 0; b < n_bands && !inside; b++) {
                inside = c[2] + half >= bands[2 * b] && c[2] - half <= bands[2 * b + 1];
            }
            if (!inside) continue;
            if (k < capacity) out[k] = leaf_of(it);
            k++;
        }
        *count = k;
        return any ? 1 : 0;
    });
}

void stw_octree_prune(stw_octree *tree) {
    try {
        tree->tree.prune();
    } catch (...) {
    }
}

int stw_octree_equal(const stw_octree *a, const stw_octree *b) {
    try {
        return a->tree == b->tree ? 1 : 0;
    } catch (...) {
        return 0;
    }
}

int stw_octree_write_bt(const stw_octree *tree, const char *path, stw_error *err) {
    return guarded(err, -1, [&]() {
        if (!tree->tree.writeBinaryConst(std::string(path))) {
            set_error(err, 2, "cannot write the file");
            return -1;
        }
        return 0;
    });
}

int stw_octree_write_ot(const stw_octree *tree, const char *path, stw_error *err) {
    return guarded(err, -1, [&]() {
        if (!tree->tree.write(std::string(path))) {
            set_error(err, 2, "cannot write the file");
            return -1;
        }
        return 0;
    });
}

uint8_t *stw_octree_bt_bytes(const stw_octree *tree, size_t *len, stw_error *err) {
    return guarded(err, static_cast<uint8_t *>(nullptr), [&]() -> uint8_t * {
        std::stringstream s(std::ios_base::in | std::ios_base::out | std::ios_base::binary);
        if (!tree->tree.writeBinaryConst(s)) {
            set_error(err, 2, "cannot serialise the tree");
            return nullptr;
        }
        std::string bytes = s.str();
        uint8_t *out = static_cast<uint8_t *>(std::malloc(bytes.size() == 0 ? 1 : bytes.size()));
        if (out == nullptr) {
            set_error(err, 4, "out of memory");
            return nullptr;
        }
        std::memcpy(out, bytes.data(), bytes.size());
        *len = bytes.size();
        return out;
    });
}

stw_octree *stw_octree_from_bt_bytes(const uint8_t *data, size_t len, stw_error *err) {
    return guarded(err, static_cast<stw_octree *>(nullptr), [&]() -> stw_octree * {
        std::string bytes(reinterpret_cast<const char *>(data), len);
        std::istringstream in(bytes, std::ios_base::in | std::ios_base::binary);
        return from_stream_bt(in, err);
    });
}

stw_octree *stw_octree_from_ot_bytes(const uint8_t *data, size_t len, stw_error *err) {
    return guarded(err, static_cast<stw_octree *>(nullptr), [&]() -> stw_octree * {
        std::string bytes(reinterpret_cast<const char *>(data), len);
        std::istringstream in(bytes, std::ios_base::in | std::ios_base::binary);
        octomap::AbstractOcTree *read = octomap::AbstractOcTree::read(in);
        if (read == nullptr) {
            set_error(err, 2, "not a readable OctoMap (.ot) stream");
            return nullptr;
        }
        octomap::OcTree *tree = dynamic_cast<octomap::OcTree *>(read);
        if (tree == nullptr) {
            delete read;
            set_error(err, 2, "an .ot stream of another tree type than OcTree");
            return nullptr;
        }
        stw_octree *out = new stw_octree(*tree);
        delete tree;
        return out;
    });
}

void stw_buffer_free(uint8_t *buffer) { std::free(buffer); }

}  // extern "C"
