/* bakecli_mikkfast.c: MikkTSpace for triangle lists, written for bakecli (same zlib
 * terms as mikktspace.c), the same tangents and signs as mikktspace.c's genTangSpacePairing
 * (bakecli_mikk.c's bakecli_mikk_tangents) bit for bit, in a fraction of its time.
 *
 * Layout as bakecli_mikk.c: corner 3*f + k of the flat arrays is vertex k of triangle f;
 * positions and normals 3 floats per corner, texture coordinates 2; out, a tangent (3
 * floats) and a sign (1 float) per corner, every corner written.
 *
 * The reference's stages, each reproduced exactly (same float operations in the same
 * order; compiled with build.py's flags, no contraction and no reassociation), with the
 * parts that do not depend on order computed another way:
 *
 * - Weld (GenerateSharedVerticesIndexList): the same bounding box, the same 2048 cells on
 *   the same axis, and MergeVertsFast's partitions on each cell's corners in the same
 *   order, so each welded corner gets the reference's representative (the first
 *   identical corner in the order the partitions leave). Cells are independent: split
 *   over threads. A cell's keys (position, normal, uv) are gathered once; where a cell's
 *   classes of identical corners (a hash table) show that a part holds no corner with a
 *   twin, that part is not partitioned further (its order matters nowhere). The
 *   partition's swaps are found without a branch per corner (merge_verts says why they
 *   are the reference's).
 * - Degenerate triangles (two welded corners on one position) leave the good triangles in
 *   their order (DegenPrologue) and afterwards copy the frame of the first good corner
 *   with their welded id (DegenEpilogue): found as the first entry of that id's fan.
 * - InitTriInfo: per triangle, in parallel, and with it what GenerateTSpaces and
 *   EvalTspace compute of each corner alone (vOs projected and normalised, the angle).
 * - Pairing (BuildNeighborsFast): the reference sorts all edges by (smaller id, larger id,
 *   triangle) except its last run of equal smaller id, which keeps the order its first
 *   quicksort left (basis "mikktspace"; "mikktspace-blender" sorts that run too). Every
 *   other run is built sorted from the welded id's fan of triangles, and pairs as the
 *   reference pairs a run, in parallel over ids. For the last run the reference's first
 *   quicksort is replayed on the edges' keys, recursing only into the parts that hold the
 *   last key (the other parts cannot change that run's order).
 * - Groups (Build4RuleGroups) and their frames (GenerateTSpaces, EvalTspace): a group lives
 *   in one welded id's fan. Where no triangle of the fan is "group with any" (zero UV area),
 *   a group is the connected component of same-orientation triangles in the fan, which
 *   does not depend on the order it is found in: fans in parallel. EvalTspace sums over a
 *   subgroup's triangles in ascending order, as the reference sorts them. Fans with a
 *   group-with-any triangle (whose orientation is set by the first group to reach it,
 *   over the whole mesh) are grouped afterwards by the reference's own sequential
 *   traversal, over those fans' corners in the reference's order.
 * - The subgroup test at the 180 degree threshold (fThresCos = cos(pi) in float, -1) is
 *   made between every pair of a group's members, as the reference makes it; a group
 *   whose members all pass is one subgroup (the usual case), else each member's subgroup
 *   is evaluated on its own, as the reference does.
 *
 * Threads: pthreads (Windows: the shares run one after another); no result depends on
 * their number. Memory: below the reference's peak (bench/mikk_bench.py measures both).
 *
 * Returns 1 on success, 0 when out of memory, 2 when an input is not finite (NaN or
 * infinite: the caller uses the reference path, whose handling of them this code does
 * not reproduce). */
#if defined(__linux__) && !defined(_DEFAULT_SOURCE)
#define _DEFAULT_SOURCE  /* madvise */
#endif
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#ifndef _WIN32
#include <pthread.h>
#endif
#ifdef __linux__
#include <sys/mman.h>
#endif

#ifndef M_PI
#define M_PI 3.1415926535897932384626433832795
#endif

#ifdef _MSC_VER
#define FM_NOINLINE __declspec(noinline)
#else
#define FM_NOINLINE __attribute__((noinline))
#endif

#ifdef FM_TIMING
#include <stdio.h>
#include <time.h>
static double fm_now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
#define FM_MARK(name) do { double _t = fm_now(); fprintf(stderr, "  %-10s %7.1f ms\n", name, 1e3 * (_t - fm_t0)); fm_t0 = _t; } while (0)
#else
#define FM_MARK(name) ((void) 0)
#endif

#define FM_MAX_THREADS 64
#define FM_CELLS 2048
#define FM_SORT_SEED 39871946u
#define FM_ORIENT 8
#define FM_GWA 4

/* ---- vector helpers: mikktspace.c's, the same operations in the same order ---- */

typedef struct { float x, y, z; } V3;

static V3 v3_at(const float *p) { V3 r; r.x = p[0]; r.y = p[1]; r.z = p[2]; return r; }
static int veq(const V3 a, const V3 b) { return (a.x == b.x) && (a.y == b.y) && (a.z == b.z); }
static V3 vadd(const V3 a, const V3 b) { V3 r; r.x = a.x + b.x; r.y = a.y + b.y; r.z = a.z + b.z; return r; }
static V3 vsub(const V3 a, const V3 b) { V3 r; r.x = a.x - b.x; r.y = a.y - b.y; r.z = a.z - b.z; return r; }
static V3 vscale(const float s, const V3 v) { V3 r; r.x = s * v.x; r.y = s * v.y; r.z = s * v.z; return r; }
static float length_sq(const V3 v) { return v.x * v.x + v.y * v.y + v.z * v.z; }
static float length(const V3 v) { return sqrtf(length_sq(v)); }
static V3 normalize(const V3 v) { return vscale(1 / length(v), v); }
static float vdot(const V3 a, const V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static int not_zero(const float x) { return fabsf(x) > FLT_MIN; }
static int vnot_zero(const V3 v) { return not_zero(v.x) || not_zero(v.y) || not_zero(v.z); }

/* ---- threads: run fn(ctx, tid, n) for tid in 0..n-1; results never depend on n ---- */

typedef void (*TaskFn)(void *ctx, int tid, int n);
typedef struct { TaskFn fn; void *ctx; int tid, n; } TaskArg;

#ifndef _WIN32
static void *task_main(void *arg)
{
	TaskArg *a = (TaskArg *) arg;
	a->fn(a->ctx, a->tid, a->n);
	return NULL;
}
#endif

static void run_parallel(TaskFn fn, void *ctx, int n)
{
#ifndef _WIN32
	pthread_t th[FM_MAX_THREADS];
	TaskArg args[FM_MAX_THREADS];
	int started[FM_MAX_THREADS];
	int t;
	for (t = 1; t < n; t++) {
		args[t].fn = fn; args[t].ctx = ctx; args[t].tid = t; args[t].n = n;
		started[t] = pthread_create(&th[t], NULL, task_main, &args[t]) == 0;
	}
	fn(ctx, 0, n);
	for (t = 1; t < n; t++) {
		if (started[t]) pthread_join(th[t], NULL);
		else fn(ctx, t, n);  /* no thread: run its share here */
	}
#else  /* no thread library assumed: the shares one after another, the same result */
	int t;
	for (t = 0; t < n; t++) fn(ctx, t, n);
#endif
}

static int64_t share_lo(int64_t total, int tid, int n) { return total * tid / n; }

/* malloc, asking Linux for huge pages on a large block (where transparent huge pages are
 * "madvise"): most of this code's time would otherwise go to faulting in 4 KiB pages */
static void *big_alloc(size_t bytes)
{
	void *p = malloc(bytes ? bytes : 1);
#if defined(__linux__) && defined(MADV_HUGEPAGE)
	if (p != NULL && bytes >= ((size_t) 4 << 20)) {
		const uintptr_t huge = (uintptr_t) 2 << 20;
		const uintptr_t lo = ((uintptr_t) p + huge - 1) & ~(huge - 1);
		const uintptr_t hi = ((uintptr_t) p + bytes) & ~(huge - 1);
		if (hi > lo) madvise((void *) lo, hi - lo, MADV_HUGEPAGE);
	}
#endif
	return p;
}

/* ---- the state of one call ---- */

typedef struct { float x, y, z; int index; } TmpVert;  /* MergeVertsFast's STmpVert */
typedef struct { int i1, f, e; } Edge;  /* larger id, good triangle, edge number */

typedef struct {
	int faces, corners, threads, pair_every_twin;
	const float *pos, *nrm, *uv;
	float *tangent, *sign;
	/* weld */
	int finite;
	float bmin[FM_MAX_THREADS][3], bmax[FM_MAX_THREADS][3];
	int channel; float fmin, fmax;
	unsigned short *cell;
	int *cell_count;  /* [threads][FM_CELLS] */
	int cell_start[FM_CELLS + 1];
	int *table, *rep;
	int cell_split[FM_MAX_THREADS + 1];
	/* triangles */
	int *good_count;  /* [threads] */
	int *good_of_face, *face_of_good, good, degenerate, gwa, last_key;
	int *tv;          /* welded ids of good triangle corners, 3 per good triangle */
	float *tri_ot;    /* per good triangle: vOt (InitTriInfo's) */
	unsigned char *flag;
	int part_gwa[FM_MAX_THREADS], part_last[FM_MAX_THREADS];
	/* fans: for each welded id, its good corners 3*g + k in ascending order */
	int *fan_start, *fan, max_fan;
	int id_split[FM_MAX_THREADS + 1];
	int part_max_fan[FM_MAX_THREADS];
	/* neighbours and groups */
	int *neighbor;    /* FaceNeighbors, 3 per good triangle */
	int *assigned;    /* group of each good corner (numbered within its id's fan); the
	                   * weld's table, reused */
	unsigned char *dirty;  /* per welded id: its fan has a group-with-any triangle */
	int failed[FM_MAX_THREADS];
	float thres_cos;
} Ctx;

/* ---- weld ---- */

static void task_bbox(void *vctx, int tid, int n)
{
	Ctx *c = (Ctx *) vctx;
	const int64_t lo = share_lo(c->corners, tid, n), hi = share_lo(c->corners, tid + 1, n);
	int64_t i;
	float mn[3], mx[3];
	int finite = 1, k;
	if (lo >= hi) { c->bmin[tid][0] = NAN; return; }
	for (k = 0; k < 3; k++) mn[k] = mx[k] = c->pos[3 * lo + k];
	for (i = lo; i < hi; i++) {
		const float *p = c->pos + 3 * i, *q = c->nrm + 3 * i, *t = c->uv + 2 * i;
		finite &= isfinite(p[0]) && isfinite(p[1]) && isfinite(p[2]) && isfinite(q[0])
		          && isfinite(q[1]) && isfinite(q[2]) && isfinite(t[0]) && isfinite(t[1]);
		for (k = 0; k < 3; k++) {  /* the reference's loop: strict comparisons */
			if (mn[k] > p[k]) mn[k] = p[k];
			else if (mx[k] < p[k]) mx[k] = p[k];
		}
	}
	for (k = 0; k < 3; k++) { c->bmin[tid][k] = mn[k]; c->bmax[tid][k] = mx[k]; }
	c->failed[tid] = !finite;
}

/* it is IMPORTANT that this is a function call, as in the reference (FindGridCell) */
static FM_NOINLINE int grid_cell(const float fMin, const float fMax, const float fVal)
{
	const float fIndex = FM_CELLS * ((fVal - fMin) / (fMax - fMin));
	const int iIndex = (int) fIndex;
	return iIndex < FM_CELLS ? (iIndex >= 0 ? iIndex : 0) : (FM_CELLS - 1);
}

static void task_cells(void *vctx, int tid, int n)
{
	Ctx *c = (Ctx *) vctx;
	const int64_t lo = share_lo(c->corners, tid, n), hi = share_lo(c->corners, tid + 1, n);
	int *count = c->cell_count + (int64_t) tid * FM_CELLS;
	int64_t i;
	memset(count, 0, sizeof(int) * FM_CELLS);
	for (i = lo; i < hi; i++) {
		const int cell = grid_cell(c->fmin, c->fmax, c->pos[3 * i + c->channel]);
		c->cell[i] = (unsigned short) cell;
		++count[cell];
		c->rep[i] = (int) i;
	}
}

static void task_scatter(void *vctx, int tid, int n)
{
	Ctx *c = (Ctx *) vctx;
	const int64_t lo = share_lo(c->corners, tid, n), hi = share_lo(c->corners, tid + 1, n);
	int *next = c->cell_count + (int64_t) tid * FM_CELLS;  /* turned into offsets */
	int64_t i;
	for (i = lo; i < hi; i++) c->table[next[c->cell[i]]++] = (int) i;
}

/* a corner's welding key: position, normal, uv, -0.0 as 0.0 (== on finite floats) */
static uint32_t key_bits(float x)
{
	uint32_t u;
	if (x == 0.0f) x = 0.0f;
	memcpy(&u, &x, 4);
	return u;
}

/* A corner's welding key, gathered per cell (FM_KEY floats: position, normal, uv) */
#define FM_KEYLEN 8

static int same_key(const float *a, const float *b)
{
	return a[0] == b[0] && a[1] == b[1] && a[2] == b[2] && a[3] == b[3] && a[4] == b[4]
	       && a[5] == b[5] && a[6] == b[6] && a[7] == b[7];
}

/* a hash of a welding key (equal keys, -0.0 = 0.0, hash equally) */
static uint64_t key_hash(const float *k)
{
	const uint64_t h = ((uint64_t) key_bits(k[0]) * 0x9E3779B97F4A7C15ull
	                    ^ (uint64_t) key_bits(k[1]) * 0xC2B2AE3D27D4EB4Full
	                    ^ (uint64_t) key_bits(k[2]) * 0x165667B19E3779F9ull)
	                   + ((uint64_t) key_bits(k[3]) * 0xD6E8FEB86659FD93ull
	                    ^ (uint64_t) key_bits(k[4]) * 0xFF51AFD7ED558CCDull
	                    ^ (uint64_t) key_bits(k[5]) * 0xC4CEB9FE1A85EC53ull)
	                   + ((uint64_t) key_bits(k[6]) * 0x94D049BB133111EBull
	                    ^ (uint64_t) key_bits(k[7]) * 0xBF58476D1CE4E5B9ull);
	return h ^ (h >> 29);
}

/* One cell's welding state. A cell's corners are entries 0..E-1 (cell order); `cls[e]`
 * is the first entry of e's class (equal position, normal and uv: == on finite floats,
 * so -0.0 = 0.0), `shared[e]` whether the class has more members, `first[e0]` the
 * corner that represents class e0 (the first in the order MergeVertsFast's partitions
 * leave), -1 until found. */
typedef struct {
	const int *entry;
	float *key;  /* FM_KEYLEN floats per entry, gathered in cell order */
	int *cls, *first, *slot;
	unsigned char *shared;
	int slots;
	int compare;  /* no classes: the leaves compare corners as the reference does */
	unsigned char *below;  /* merge_verts' scratch: entries below the separation */
	int *up, *down;        /* and the entries it swaps */
	int welded;   /* corners welded to an earlier one in this cell (compare mode) */
} Cell;

typedef struct { float mn[3], mx[3]; int shared; } Box;

/* an empty box: the first point added replaces both bounds (inputs are finite) */
static void box_start(Box *b)
{
	b->mn[0] = b->mn[1] = b->mn[2] = INFINITY;
	b->mx[0] = b->mx[1] = b->mx[2] = -INFINITY;
	b->shared = 0;
}

#define FM_BOX_ADD(b, t, sh) do { \
	const float bx_ = (t).x, by_ = (t).y, bz_ = (t).z; \
	if ((b).mn[0] > bx_) (b).mn[0] = bx_; \
	if ((b).mx[0] < bx_) (b).mx[0] = bx_; \
	if ((b).mn[1] > by_) (b).mn[1] = by_; \
	if ((b).mx[1] < by_) (b).mx[1] = by_; \
	if ((b).mn[2] > bz_) (b).mn[2] = bz_; \
	if ((b).mx[2] < bz_) (b).mx[2] = bz_; \
	(b).shared += (sh); } while (0)

/* The leaf of MergeVertsFast: each corner takes the representative of the first corner of
 * its class in the leaf's order (a class never spans two leaves: equal positions always
 * fall on one side of a partition). */
static void weld_leaf(Ctx *c, Cell *cell, const TmpVert *tmp, int L, int R)
{
	int l;
	if (cell->compare && R - L < 48) {  /* the reference's own search */
		for (l = L; l <= R; l++) {
			const int e = tmp[l].index;
			int l2;
			for (l2 = L; l2 < l; l2++) {
				const int e2 = tmp[l2].index;
				if (same_key(cell->key + FM_KEYLEN * e, cell->key + FM_KEYLEN * e2)) {
					c->rep[cell->entry[e]] = c->rep[cell->entry[e2]];
					cell->welded++;
					break;
				}
			}
		}
		return;
	}
	if (cell->compare) {  /* a large leaf: its classes through the table, in leaf order */
		int size = 64, mask;
		while (size < 2 * (R - L + 1)) size *= 2;  /* within cell->slots */
		mask = size - 1;
		for (l = 0; l < size; l++) cell->slot[l] = -1;
		for (l = L; l <= R; l++) {
			const int e = tmp[l].index;
			const float *key = cell->key + FM_KEYLEN * e;
			int h = (int) (key_hash(key) & (uint64_t) mask);
			while (cell->slot[h] >= 0 && !same_key(key, cell->key + FM_KEYLEN * cell->slot[h])) h = (h + 1) & mask;
			if (cell->slot[h] >= 0) { c->rep[cell->entry[e]] = c->rep[cell->entry[cell->slot[h]]]; cell->welded++; }
			else cell->slot[h] = e;
		}
		return;
	}
	for (l = L; l <= R; l++) {
		const int e = tmp[l].index;
		if (cell->shared[e]) {
			const int e0 = cell->cls[e], corner = cell->entry[e];
			if (cell->first[e0] < 0) cell->first[e0] = corner;
			c->rep[corner] = cell->first[e0];
		}
	}
}

/* MergeVertsFast: the same partitions, in the same order. The bounding box of a part
 * (min and max per axis; which of -0.0 and 0.0 a tie keeps changes no comparison) is
 * gathered while its parent is partitioned, and a part with no corner of a shared class
 * is not partitioned further (nothing in it welds, and its order matters nowhere else). */
static void merge_verts(Ctx *c, Cell *cell, TmpVert *tmp, const int iL_in, const int iR_in, const Box *box)
{
	int channel = 0;
	float dx, dy, dz, fSep, lo, hi;
	Box left, right;
	dx = box->mx[0] - box->mn[0]; dy = box->mx[1] - box->mn[1]; dz = box->mx[2] - box->mn[2];
	if (dy > dx && dy > dz) channel = 1;
	else if (dz > dx) channel = 2;
	lo = box->mn[channel]; hi = box->mx[channel];
	fSep = 0.5f * (hi + lo);
	if (!isfinite(fSep)) return;  /* the reference stops here too */
	if (fSep >= hi || fSep <= lo) { weld_leaf(c, cell, tmp, iL_in, iR_in); return; }
	box_start(&left); box_start(&right);
	{
		/* The reference's partition (a Hoare scan: from the left to an entry not below
		 * fSep, from the right to one below it, swap, go on) leaves the m entries below
		 * fSep in [iL_in, iL_in + m) and swaps the k-th entry not below fSep in that range
		 * (counted from the left) with the k-th entry below it in [iL_in + m, iR_in]
		 * (counted from the right); every other entry stays. The same swaps, found
		 * without a branch per entry (the comparisons are unpredictable). */
		const int n = iR_in - iL_in + 1;
		unsigned char *below = cell->below;
		int *up = cell->up, *down = cell->down;
		int e, m = 0, q = 0, r = 0, iL, iR;
		for (e = 0; e < n; e++) {
			const float val = channel == 0 ? tmp[iL_in + e].x : (channel == 1 ? tmp[iL_in + e].y : tmp[iL_in + e].z);
			below[e] = (unsigned char) (val < fSep);
			m += below[e];
		}
		for (e = 0; e < m; e++) { up[q] = e; q += !below[e]; }
		for (e = n - 1; e >= m; e--) { down[r] = e; r += below[e]; }
		for (e = 0; e < q; e++) {
			const TmpVert t = tmp[iL_in + up[e]];
			tmp[iL_in + up[e]] = tmp[iL_in + down[e]];
			tmp[iL_in + down[e]] = t;
		}
		iR = iL_in + m - 1;
		iL = iL_in + m;
		for (e = iL_in; e <= iR; e++) FM_BOX_ADD(left, tmp[e], (int) cell->shared[tmp[e].index]);
		for (e = iL; e <= iR_in; e++) FM_BOX_ADD(right, tmp[e], (int) cell->shared[tmp[e].index]);
		if (iL_in < iR && left.shared > 0) merge_verts(c, cell, tmp, iL_in, iR, &left);
		if (iL < iR_in && right.shared > 0) merge_verts(c, cell, tmp, iL, iR_in, &right);
	}
}

/* classes of a cell's entries through a hash table; returns whether any is shared */
static int cell_classes(const Ctx *c, Cell *cell, int entries)
{
	const int mask = cell->slots - 1;
	int e, any = 0;
	for (e = 0; e < cell->slots; e++) cell->slot[e] = -1;
	(void) c;
	for (e = 0; e < entries; e++) {
		const float *key = cell->key + FM_KEYLEN * e;
		int h = (int) (key_hash(key) & (uint64_t) mask);
		cell->shared[e] = 0;
		while (cell->slot[h] >= 0 && !same_key(key, cell->key + FM_KEYLEN * cell->slot[h])) h = (h + 1) & mask;
		if (cell->slot[h] >= 0) {
			const int e0 = cell->slot[h];
			cell->cls[e] = e0;
			cell->shared[e] = cell->shared[e0] = 1;
			any = 1;
		} else {
			cell->slot[h] = e;
			cell->cls[e] = e;
		}
	}
	return any;
}

static void task_weld(void *vctx, int tid, int n)
{
	Ctx *c = (Ctx *) vctx;
	int k, most = 0, slots = 64, compare_next = 0;
	TmpVert *tmp;
	Cell cell;
	(void) n;
	for (k = c->cell_split[tid]; k < c->cell_split[tid + 1]; k++)
		if (most < c->cell_start[k + 1] - c->cell_start[k]) most = c->cell_start[k + 1] - c->cell_start[k];
	if (most < 2) return;
	while (slots < 2 * most) slots *= 2;
	tmp = (TmpVert *) malloc(sizeof(TmpVert) * most);
	cell.cls = (int *) malloc(sizeof(int) * most);
	cell.first = (int *) malloc(sizeof(int) * most);
	cell.slot = (int *) malloc(sizeof(int) * slots);
	cell.shared = (unsigned char *) malloc(most);
	cell.below = (unsigned char *) malloc(most);
	cell.key = (float *) malloc(sizeof(float) * FM_KEYLEN * most);
	cell.up = (int *) malloc(sizeof(int) * most);
	cell.down = (int *) malloc(sizeof(int) * most);
	if (!tmp || !cell.cls || !cell.first || !cell.slot || !cell.shared || !cell.below || !cell.up
	    || !cell.down || !cell.key) c->failed[tid] = 1;
	else for (k = c->cell_split[tid]; k < c->cell_split[tid + 1]; k++) {
		const int entries = c->cell_start[k + 1] - c->cell_start[k];
		Box box;
		int e;
		if (entries < 2) continue;
		cell.entry = c->table + c->cell_start[k];
		cell.slots = 64;
		while (cell.slots < 2 * entries) cell.slots *= 2;
		/* Where most corners weld (smooth normals), classes found first prune nothing:
		 * the leaves then compare corners as the reference does. Chosen from the last
		 * cell; either way the same representatives. */
		for (e = 0; e < entries; e++) {  /* one gather: the cell's corners lie all over */
			const int64_t corner = cell.entry[e];
			float *key = cell.key + FM_KEYLEN * e;
			const float *p = c->pos + 3 * corner, *q = c->nrm + 3 * corner, *t = c->uv + 2 * corner;
			key[0] = p[0]; key[1] = p[1]; key[2] = p[2]; key[3] = q[0]; key[4] = q[1]; key[5] = q[2];
			key[6] = t[0]; key[7] = t[1];
		}
		cell.compare = compare_next;
		cell.welded = 0;
		if (cell.compare) memset(cell.shared, 1, (size_t) entries);
		else {
			int shared = 0;
			if (!cell_classes(c, &cell, entries)) { compare_next = 0; continue; }  /* nothing welds */
			for (e = 0; e < entries; e++) shared += cell.shared[e];
			compare_next = 2 * shared > entries;
		}
		box_start(&box);
		for (e = 0; e < entries; e++) {
			const float *p = cell.key + FM_KEYLEN * e;
			tmp[e].x = p[0]; tmp[e].y = p[1]; tmp[e].z = p[2]; tmp[e].index = e;
			cell.first[e] = -1;
			FM_BOX_ADD(box, tmp[e], cell.shared[e]);
		}
		merge_verts(c, &cell, tmp, 0, entries - 1, &box);
		if (cell.compare) compare_next = 4 * cell.welded > entries;
	}
	free(tmp); free(cell.cls); free(cell.first); free(cell.slot); free(cell.shared);
	free(cell.below); free(cell.up); free(cell.down); free(cell.key);
}

/* ---- triangles ---- */

static int is_degenerate(const Ctx *c, int f)
{
	const V3 p0 = v3_at(c->pos + 3 * (int64_t) c->rep[3 * (int64_t) f + 0]);
	const V3 p1 = v3_at(c->pos + 3 * (int64_t) c->rep[3 * (int64_t) f + 1]);
	const V3 p2 = v3_at(c->pos + 3 * (int64_t) c->rep[3 * (int64_t) f + 2]);
	return veq(p0, p1) || veq(p0, p2) || veq(p1, p2);
}

static void task_count_good(void *vctx, int tid, int n)
{
	Ctx *c = (Ctx *) vctx;
	const int64_t lo = share_lo(c->faces, tid, n), hi = share_lo(c->faces, tid + 1, n);
	int64_t f;
	int good = 0;
	for (f = lo; f < hi; f++) {
		const int bad = is_degenerate(c, (int) f);
		c->good_of_face[f] = bad ? -1 : 0;
		good += !bad;
	}
	c->good_count[tid] = good;
}

static void write_default(Ctx *c, int64_t corner)
{
	c->tangent[3 * corner + 0] = 1.0f;
	c->tangent[3 * corner + 1] = 0.0f;
	c->tangent[3 * corner + 2] = 0.0f;
	c->sign[corner] = -1.0f;
}

/* InitTriInfo for triangles, on the welded corners */
static void init_tri(Ctx *c, int g, int f)
{
	const int i1 = c->rep[3 * (int64_t) f + 0], i2 = c->rep[3 * (int64_t) f + 1], i3 = c->rep[3 * (int64_t) f + 2];
	const V3 v1 = v3_at(c->pos + 3 * (int64_t) i1), v2 = v3_at(c->pos + 3 * (int64_t) i2), v3 = v3_at(c->pos + 3 * (int64_t) i3);
	const float *t1 = c->uv + 2 * (int64_t) i1, *t2 = c->uv + 2 * (int64_t) i2, *t3 = c->uv + 2 * (int64_t) i3;
	const float t21x = t2[0] - t1[0], t21y = t2[1] - t1[1];
	const float t31x = t3[0] - t1[0], t31y = t3[1] - t1[1];
	const V3 d1 = vsub(v2, v1), d2 = vsub(v3, v1);
	const float fSignedAreaSTx2 = t21x * t31y - t21y * t31x;
	V3 vOs = vsub(vscale(t31y, d1), vscale(t21y, d2));
	V3 vOt = vadd(vscale(-t31x, d1), vscale(t21x, d2));
	V3 os = {0.0f, 0.0f, 0.0f}, ot = {0.0f, 0.0f, 0.0f};
	int flag = FM_GWA | (fSignedAreaSTx2 > 0 ? FM_ORIENT : 0);
	if (not_zero(fSignedAreaSTx2)) {
		const float fAbsArea = fabsf(fSignedAreaSTx2);
		const float fLenOs = length(vOs), fLenOt = length(vOt);
		const float fS = (flag & FM_ORIENT) == 0 ? (-1.0f) : 1.0f;
		if (not_zero(fLenOs)) os = vscale(fS / fLenOs, vOs);
		if (not_zero(fLenOt)) ot = vscale(fS / fLenOt, vOt);
		if (not_zero(fLenOs / fAbsArea) && not_zero(fLenOt / fAbsArea)) flag &= ~FM_GWA;
	}
	c->flag[g] = (unsigned char) flag;
	c->tri_ot[3 * (int64_t) g + 0] = ot.x; c->tri_ot[3 * (int64_t) g + 1] = ot.y; c->tri_ot[3 * (int64_t) g + 2] = ot.z;
	c->tv[3 * (int64_t) g + 0] = i1; c->tv[3 * (int64_t) g + 1] = i2; c->tv[3 * (int64_t) g + 2] = i3;
	{
		/* What GenerateTSpaces and EvalTspace compute of a corner depends on the corner
		 * alone: its triangle's vOs and vOt projected into the plane of the normal of the
		 * corner's welded id (the group's representative, whose id it shares), normalised,
		 * and the triangle's angle there. vOs and the angle are computed here, once per
		 * corner, and kept in the corner's output slots (tangent: vOs, sign: the angle)
		 * until its group replaces them; vOt enters only the subgroup test of groups of
		 * two or more corners (group_frames). */
		const int ids[3] = {i1, i2, i3};
		const V3 p[3] = {v1, v2, v3};
		int k;
		for (k = 0; k < 3; k++) {
			const V3 n = v3_at(c->nrm + 3 * (int64_t) ids[k]);
			const int64_t corner = 3 * (int64_t) f + k;
			float *out = c->tangent + 3 * corner;
			V3 pos_os = vsub(os, vscale(vdot(n, os), n));
			V3 e1 = vsub(p[k > 0 ? k - 1 : 2], p[k]), e2 = vsub(p[k < 2 ? k + 1 : 0], p[k]);
			float fCos;
			if (vnot_zero(pos_os)) pos_os = normalize(pos_os);
			e1 = vsub(e1, vscale(vdot(n, e1), n)); if (vnot_zero(e1)) e1 = normalize(e1);
			e2 = vsub(e2, vscale(vdot(n, e2), n)); if (vnot_zero(e2)) e2 = normalize(e2);
			fCos = vdot(e1, e2); fCos = fCos > 1 ? 1 : (fCos < (-1) ? (-1) : fCos);
			out[0] = pos_os.x; out[1] = pos_os.y; out[2] = pos_os.z;
			c->sign[corner] = (float) acos(fCos);
		}
	}
}

static void task_triangles(void *vctx, int tid, int n)
{
	Ctx *c = (Ctx *) vctx;
	const int64_t lo = share_lo(c->faces, tid, n), hi = share_lo(c->faces, tid + 1, n);
	int64_t f;
	int g = 0, t, gwa = 0, last = -1;
	for (t = 0; t < tid; t++) g += c->good_count[t];
	for (f = lo; f < hi; f++) {
		if (c->good_of_face[f] < 0) continue;
		c->good_of_face[f] = g;
		c->face_of_good[g] = (int) f;
		init_tri(c, g, (int) f);
		gwa += (c->flag[g] & FM_GWA) != 0;
		{  /* the last run's key: the largest middle id of a triangle */
			const int *v = c->tv + 3 * (int64_t) g;
			const int a = v[0] < v[1] ? v[0] : v[1], b = v[0] < v[1] ? v[1] : v[0];
			const int mid = v[2] < a ? a : (v[2] > b ? b : v[2]);
			if (last < mid) last = mid;
		}
		c->neighbor[3 * (int64_t) g + 0] = c->neighbor[3 * (int64_t) g + 1] = c->neighbor[3 * (int64_t) g + 2] = -1;
		++g;
	}
	c->part_gwa[tid] = gwa;
	c->part_last[tid] = last;
}

/* ---- fans: for each welded id its good corners, counted and placed by id ranges ---- */

static void task_fan_count(void *vctx, int tid, int n)
{
	Ctx *c = (Ctx *) vctx;
	const int lo = (int) share_lo(c->corners, tid, n), hi = (int) share_lo(c->corners, tid + 1, n);
	const int64_t m = 3 * (int64_t) c->good;
	int64_t i;
	for (i = lo + 1; i <= hi; i++) c->fan_start[i] = 0;  /* this range's counts */
	for (i = 0; i < m; i++) {
		const int v = c->tv[i];
		if (v >= lo && v < hi) ++c->fan_start[v + 1];
	}
}

static void task_fan_place(void *vctx, int tid, int n)
{
	Ctx *c = (Ctx *) vctx;
	const int lo = (int) share_lo(c->corners, tid, n), hi = (int) share_lo(c->corners, tid + 1, n);
	const int64_t m = 3 * (int64_t) c->good;
	int64_t i;
	int *next = (int *) malloc(sizeof(int) * (size_t) (hi - lo + 1)), most = 0;
	if (next == NULL) { c->failed[tid] = 1; return; }
	for (i = lo; i < hi; i++) {
		next[i - lo] = c->fan_start[i];
		if (most < c->fan_start[i + 1] - c->fan_start[i]) most = c->fan_start[i + 1] - c->fan_start[i];
	}
	for (i = 0; i < m; i++) {
		const int v = c->tv[i];
		if (v >= lo && v < hi) c->fan[next[v - lo]++] = (int) i;
	}
	free(next);
	c->part_max_fan[tid] = most;
}

/* ---- pairing ---- */

/* a run of edges (i0, i1) in the reference's order: each unpaired edge takes the first
 * later unpaired edge of the run with the opposite direction (BuildNeighborsFast) */
static void pair_run(Ctx *c, const Edge *e, int count)
{
	int i, j;
	for (i = 0; i < count; i++) {
		const int f = e[i].f, ea = e[i].e;
		int *na = &c->neighbor[3 * (int64_t) f + ea];
		const int a0 = c->tv[3 * (int64_t) f + ea];
		if (*na != -1) continue;
		for (j = i + 1; j < count; j++) {
			const int t = e[j].f, eb = e[j].e;
			if (c->tv[3 * (int64_t) t + eb] != a0 && c->neighbor[3 * (int64_t) t + eb] == -1) {
				*na = t;
				c->neighbor[3 * (int64_t) t + eb] = f;
				break;
			}
		}
	}
}

/* runs of equal i1 in a bucket (edges of one smaller id), pairing each */
static void pair_runs(Ctx *c, const Edge *e, int count)
{
	int s = 0, i;
	for (i = 1; i <= count; i++)
		if (i == count || e[i].i1 != e[s].i1) { pair_run(c, e + s, i - s); s = i; }
}

/* stable sort by i1 (the entries come in ascending triangle order) */
static void sort_by_i1(Edge *e, Edge *scratch, int count)
{
	if (count <= 24) {
		int i, j;
		for (i = 1; i < count; i++) {
			const Edge x = e[i];
			for (j = i; j > 0 && e[j - 1].i1 > x.i1; j--) e[j] = e[j - 1];
			e[j] = x;
		}
	} else {
		const int half = count / 2;
		int a = 0, b = half, o = 0;
		sort_by_i1(e, scratch, half);
		sort_by_i1(e + half, scratch, count - half);
		while (a < half && b < count) scratch[o++] = (e[b].i1 < e[a].i1) ? e[b++] : e[a++];
		while (a < half) scratch[o++] = e[a++];
		while (b < count) scratch[o++] = e[b++];
		memcpy(e, scratch, sizeof(Edge) * count);
	}
}

/* the edges whose smaller id is v, in ascending triangle order */
static int bucket_edges(const Ctx *c, int v, Edge *out)
{
	int count = 0, s;
	for (s = c->fan_start[v]; s < c->fan_start[v + 1]; s++) {
		const int corner = c->fan[s], g = corner / 3, k = corner % 3;
		const int *tv = c->tv + 3 * (int64_t) g;
		const int next = tv[k < 2 ? k + 1 : 0], prev = tv[k > 0 ? k - 1 : 2];
		/* edge k runs v -> next, edge k-1 runs prev -> v; in the reference's edge order */
		const int ek = k, ep = k > 0 ? k - 1 : 2;
		if (ep < ek) {
			if (prev > v) { out[count].i1 = prev; out[count].f = g; out[count].e = ep; count++; }
			if (next > v) { out[count].i1 = next; out[count].f = g; out[count].e = ek; count++; }
		} else {
			if (next > v) { out[count].i1 = next; out[count].f = g; out[count].e = ek; count++; }
			if (prev > v) { out[count].i1 = prev; out[count].f = g; out[count].e = ep; count++; }
		}
	}
	return count;
}

static void task_pair(void *vctx, int tid, int n)
{
	Ctx *c = (Ctx *) vctx;
	Edge *e = (Edge *) malloc(sizeof(Edge) * (size_t) (2 * c->max_fan + 1));
	Edge *scratch = (Edge *) malloc(sizeof(Edge) * (size_t) (2 * c->max_fan + 1));
	int v;
	(void) n;
	if (e == NULL || scratch == NULL) { free(e); free(scratch); c->failed[tid] = 1; return; }
	for (v = c->id_split[tid]; v < c->id_split[tid + 1]; v++) {
		int count;
		if (v == c->last_key && !c->pair_every_twin) continue;  /* see pair_last_run */
		if (c->fan_start[v + 1] - c->fan_start[v] < 1) continue;
		count = bucket_edges(c, v, e);
		if (count < 2) continue;
		sort_by_i1(e, scratch, count);
		pair_runs(c, e, count);
	}
	free(e); free(scratch);
}

static unsigned int next_seed(unsigned int seed)
{
	const unsigned int t = seed & 31;
	const unsigned int r = t == 0 ? seed : ((seed << t) | (seed >> (32 - t)));
	return seed + r + 3;
}

/* QuickSortEdges(channel 0) on the edges' keys (smaller ids), recursing only into parts
 * that hold `last`. An entry is its key, or -(1 + edge) for an edge whose key is `last`
 * (the only edges whose identity matters); FM_KEY reads either as a key. */
#define FM_KEY(x) ((x) < 0 ? last : (x))
static void replay_quicksort(int *a, int iLeft, int iRight, unsigned int seed, const int last)
{
	for (;;) {
		const int elems = iRight - iLeft + 1;
		int iL, iR, mid;
		if (elems < 2) return;
		if (elems == 2) {
			if (FM_KEY(a[iLeft]) > FM_KEY(a[iRight])) { const int s = a[iLeft]; a[iLeft] = a[iRight]; a[iRight] = s; }
			return;
		}
		seed = next_seed(seed);
		iL = iLeft; iR = iRight;
		mid = FM_KEY(a[iLeft + (int) (seed % (unsigned int) elems)]);
		do {
			while (FM_KEY(a[iL]) < mid) ++iL;
			while (FM_KEY(a[iR]) > mid) --iR;
			if (iL <= iR) { const int s = a[iL]; a[iL] = a[iR]; a[iR] = s; ++iL; --iR; }
		} while (iL <= iR);
		if (iLeft < iR && mid == last) {  /* the left part can hold `last` only then */
			int k, holds = 0;
			for (k = iLeft; k <= iR && !holds; k++) holds = a[k] < 0;
			if (holds) replay_quicksort(a, iLeft, iR, seed, last);
		}
		if (!(iL < iRight)) return;
		iLeft = iL;  /* the right part holds every key above the pivot */
	}
}
#undef FM_KEY

/* The reference's last run (basis "mikktspace"): the edges of the largest smaller id, in
 * the order its first quicksort leaves them; runs of equal larger id are then sorted by
 * triangle except the last one, and pair as runs do. `a` has room for an int per edge.
 * Returns 0 when out of memory. */
static int pair_last_run(Ctx *c, int *a)
{
	const int64_t m = 3 * (int64_t) c->good;
	Edge *e;
	int64_t i;
	int count = 0, s, j;
	for (i = 0; i < m; i++) {
		const int g = (int) (i / 3), k = (int) (i % 3);
		const int i0 = c->tv[i], i1 = c->tv[3 * (int64_t) g + (k < 2 ? k + 1 : 0)];
		const int key = i0 < i1 ? i0 : i1;
		a[i] = key == c->last_key ? -(int) (1 + i) : key;
	}
	replay_quicksort(a, 0, (int) (m - 1), FM_SORT_SEED, c->last_key);
	while (count < m && a[m - 1 - count] < 0) count++;
	e = (Edge *) malloc(sizeof(Edge) * (size_t) (count + 1));
	if (e == NULL) return 0;
	for (j = 0; j < count; j++) {
		const int edge = -a[m - count + j] - 1, g = edge / 3, k = edge % 3;
		const int i0 = c->tv[edge], i1 = c->tv[3 * (int64_t) g + (k < 2 ? k + 1 : 0)];
		e[j].i1 = i0 < i1 ? i1 : i0; e[j].f = g; e[j].e = k;
	}
	s = 0;
	for (j = 1; j <= count; j++)
		if (j == count || e[j].i1 != e[s].i1) {
			if (j < count) {  /* sorted by triangle (distinct), except the last run */
				int x, y;
				for (x = s + 1; x < j; x++) {
					const Edge t = e[x];
					for (y = x; y > s && e[y - 1].f > t.f; y--) e[y] = e[y - 1];
					e[y] = t;
				}
			}
			s = j;
		}
	pair_runs(c, e, count);
	free(e);
	return 1;
}

/* ---- groups and frames ---- */

typedef struct {
	int *members, *corners, *sorted, *stack, *subset;  /* corners: 3*g + k of members */
	float *ot;  /* members' projected vOt */
	float *os;  /* members' projected vOs and angle (4 floats) */
	float *res; /* members' frames (split subgroups) */
	int cap;
} Scratch;

static int corner_of(const Ctx *c, int g, int v)
{
	const int *tv = c->tv + 3 * (int64_t) g;
	return tv[0] == v ? 0 : (tv[1] == v ? 1 : 2);
}

/* EvalTspace's vOs (the only part the output needs) over members idx[0..count-1] of a
 * group (positions in s->members, in ascending triangle order): the angle-weighted sum of
 * the projected vOs of the members that are not group-with-any, normalised */
static V3 eval_tspace(const Ctx *c, const Scratch *s, const int *idx, int count)
{
	V3 res = {0.0f, 0.0f, 0.0f};
	int i;
	for (i = 0; i < count; i++) {
		const int f = s->members[idx[i]];
		if ((c->flag[f] & FM_GWA) == 0) {
			const float *d = s->os + 4 * (int64_t) idx[i];
			res = vadd(res, vscale(d[3], v3_at(d)));
		}
	}
	if (vnot_zero(res)) res = normalize(res);
	return res;
}

/* heap sort's sift-down of idx[r] in idx[0..end-1], by members[idx[.]] */
static void sift_down(const int *members, int *idx, int r, int end)
{
	for (;;) {
		int ch = 2 * r + 1, t;
		if (ch >= end) return;
		if (ch + 1 < end && members[idx[ch + 1]] > members[idx[ch]]) ch++;
		if (members[idx[r]] >= members[idx[ch]]) return;
		t = idx[r]; idx[r] = idx[ch]; idx[ch] = t; r = ch;
	}
}

/* member positions idx[0..count-1] in ascending order of their triangles (distinct) */
static void sort_by_triangle(const int *members, int *idx, int count)
{
	int i, j;
	if (count <= 32) {
		for (i = 1; i < count; i++) {
			const int x = idx[i];
			for (j = i; j > 0 && members[idx[j - 1]] > members[x]; j--) idx[j] = idx[j - 1];
			idx[j] = x;
		}
		return;
	}
	for (i = count / 2 - 1; i >= 0; i--) sift_down(members, idx, i, count);  /* a heap sort */
	for (i = count - 1; i > 0; i--) {
		j = idx[0]; idx[0] = idx[i]; idx[i] = j;
		sift_down(members, idx, 0, i);
	}
}

static void write_corner(Ctx *c, int g, int k, const V3 t, int orient)
{
	const int64_t corner = 3 * (int64_t) c->face_of_good[g] + k;
	c->tangent[3 * corner + 0] = t.x;
	c->tangent[3 * corner + 1] = t.y;
	c->tangent[3 * corner + 2] = t.z;
	c->sign[corner] = orient ? 1.0f : (-1.0f);
}

/* the subgroup test of GenerateTSpaces between members a and b (vdot is symmetric bit
 * for bit): a group-with-any in the pair, the same triangle, or both projected
 * directions within the threshold */
static int same_subgroup(const Ctx *c, const Scratch *s, int a, int b)
{
	const float *pa = s->os + 4 * (int64_t) a, *pb = s->os + 4 * (int64_t) b;
	if (a == b) return 1;
	if (((c->flag[s->members[a]] | c->flag[s->members[b]]) & FM_GWA) != 0) return 1;
	return vdot(v3_at(pa), v3_at(pb)) > c->thres_cos
	       && vdot(v3_at(s->ot + 3 * (int64_t) a), v3_at(s->ot + 3 * (int64_t) b)) > c->thres_cos;
}

/* GenerateTSpaces for one group of welded id v: members and their corners (any order),
 * orientation */
static void group_frames(Ctx *c, Scratch *s, int count, int v, int orient)
{
	int a, b, all = 1;
	for (a = 0; a < count; a++) {  /* each member's vOs and angle, from its output slots */
		const int64_t corner = 3 * (int64_t) c->face_of_good[s->members[a]] + s->corners[a] % 3;
		const float *t = c->tangent + 3 * corner;
		float *d = s->os + 4 * (int64_t) a;
		d[0] = t[0]; d[1] = t[1]; d[2] = t[2]; d[3] = c->sign[corner];
	}
	if (count == 1) {  /* the common case of unwelded corners (flat normals) */
		const float *d = s->os;
		V3 t = {0.0f, 0.0f, 0.0f};
		if ((c->flag[s->members[0]] & FM_GWA) == 0) t = vadd(t, vscale(d[3], v3_at(d)));
		if (vnot_zero(t)) t = normalize(t);
		write_corner(c, s->members[0], s->corners[0] % 3, t, orient);
		return;
	}
	{  /* the members' vOt projected as their vOs (init_tri) */
		const V3 n = v3_at(c->nrm + 3 * (int64_t) v);
		for (a = 0; a < count; a++) {
			const V3 ot = v3_at(c->tri_ot + 3 * (int64_t) s->members[a]);
			V3 r = vsub(ot, vscale(vdot(n, ot), n));
			if (vnot_zero(r)) r = normalize(r);
			s->ot[3 * a + 0] = r.x; s->ot[3 * a + 1] = r.y; s->ot[3 * a + 2] = r.z;
		}
	}
	for (a = 0; a < count && all; a++)
		for (b = a + 1; b < count && all; b++) all = same_subgroup(c, s, a, b);
	if (all) {  /* every member's subgroup is the whole group */
		V3 t;
		for (a = 0; a < count; a++) s->sorted[a] = a;
		sort_by_triangle(s->members, s->sorted, count);
		t = eval_tspace(c, s, s->sorted, count);
		for (a = 0; a < count; a++) write_corner(c, s->members[a], s->corners[a] % 3, t, orient);
		return;
	}
	for (a = 0; a < count; a++) {  /* all frames first: writing one replaces a member's vOs */
		int m = 0;
		V3 t;
		for (b = 0; b < count; b++)
			if (same_subgroup(c, s, a, b)) s->subset[m++] = b;
		sort_by_triangle(s->members, s->subset, m);
		t = eval_tspace(c, s, s->subset, m);
		s->res[3 * a + 0] = t.x; s->res[3 * a + 1] = t.y; s->res[3 * a + 2] = t.z;
	}
	for (a = 0; a < count; a++)
		write_corner(c, s->members[a], s->corners[a] % 3, v3_at(s->res + 3 * a), orient);
}

static int scratch_init(Scratch *s, int cap)
{
	s->cap = cap;
	s->members = (int *) malloc(sizeof(int) * (size_t) (cap + 1));
	s->sorted = (int *) malloc(sizeof(int) * (size_t) (cap + 1));
	s->stack = (int *) malloc(sizeof(int) * (size_t) (2 * cap + 2));
	s->subset = (int *) malloc(sizeof(int) * (size_t) (cap + 1));
	s->corners = (int *) malloc(sizeof(int) * (size_t) (cap + 1));
	s->ot = (float *) malloc(sizeof(float) * 3 * (size_t) (cap + 1));
	s->os = (float *) malloc(sizeof(float) * 4 * (size_t) (cap + 1));
	s->res = (float *) malloc(sizeof(float) * 3 * (size_t) (cap + 1));
	return s->members && s->corners && s->sorted && s->stack && s->subset && s->ot && s->os && s->res;
}

static void scratch_free(Scratch *s)
{
	free(s->members); free(s->sorted); free(s->stack); free(s->subset); free(s->corners); free(s->ot); free(s->os); free(s->res);
}

/* Groups of one welded id whose fan has no group-with-any triangle: in the reference's
 * order of starting corners, each the component of same-orientation neighbours. */
static void clean_fan(Ctx *c, Scratch *s, int v)
{
	const int lo = c->fan_start[v], hi = c->fan_start[v + 1];
	int e, groups = 0;
	if (hi - lo == 1) {  /* one corner: its own group (a neighbour would share v) */
		s->members[0] = c->fan[lo] / 3;
		s->corners[0] = c->fan[lo];
		c->assigned[c->fan[lo]] = 0;
		group_frames(c, s, 1, v, (c->flag[c->fan[lo] / 3] & FM_ORIENT) != 0);
		return;
	}
	for (e = lo; e < hi; e++) {
		const int start = c->fan[e], g0 = start / 3;
		const int orient = (c->flag[g0] & FM_ORIENT) != 0;
		int count = 0, top = 0;
		if (c->assigned[start] != -1) continue;
		s->stack[top++] = g0;
		while (top > 0) {
			const int t = s->stack[--top], k = corner_of(c, t, v);
			int *slot = &c->assigned[3 * (int64_t) t + k];
			if (*slot != -1) continue;
			if (((c->flag[t] & FM_ORIENT) != 0) != orient) continue;
			*slot = groups;
			s->corners[count] = 3 * t + k;
			s->members[count++] = t;
			{
				const int nl = c->neighbor[3 * (int64_t) t + k], nr = c->neighbor[3 * (int64_t) t + (k > 0 ? k - 1 : 2)];
				if (nr >= 0) s->stack[top++] = nr;
				if (nl >= 0) s->stack[top++] = nl;
			}
		}
		group_frames(c, s, count, v, orient);
		++groups;
	}
}

static void task_groups(void *vctx, int tid, int n)
{
	Ctx *c = (Ctx *) vctx;
	Scratch s;
	int v;
	(void) n;
	if (!scratch_init(&s, c->max_fan)) { scratch_free(&s); c->failed[tid] = 1; return; }
	for (v = c->id_split[tid]; v < c->id_split[tid + 1]; v++) {
		int e, dirty = 0;
		if (c->fan_start[v + 1] == c->fan_start[v]) continue;
		for (e = c->fan_start[v]; e < c->fan_start[v + 1]; e++) c->assigned[c->fan[e]] = -1;
		if (c->gwa)
			for (e = c->fan_start[v]; e < c->fan_start[v + 1] && !dirty; e++)
				dirty = (c->flag[c->fan[e] / 3] & FM_GWA) != 0;
		c->dirty[v] = (unsigned char) dirty;
		if (!dirty) clean_fan(c, &s, v);
	}
	scratch_free(&s);
}

/* The reference's AssignRecur, for the fans with a group-with-any triangle, with a stack
 * of its own (a fan can hold every triangle of a mesh). The order of the visits changes
 * nothing: whether a triangle joins depends only on what was assigned before this group
 * (its corner at v, and for a group-with-any triangle, whether any of its corners is
 * assigned: this group assigns only corners at v), and the group is what is reachable
 * through the triangles that join; its members' order is not used. */
typedef struct { int id, v, orient, count; } DirtyGroup;

static void assign_from(Ctx *c, Scratch *s, int first, DirtyGroup *grp)
{
	int top = 0;
	s->stack[top++] = first;
	while (top > 0) {
		const int t = s->stack[--top], k = corner_of(c, t, grp->v);
		int *slot = &c->assigned[3 * (int64_t) t + k];
		if (*slot != -1) continue;  /* this group's already, or another's */
		if ((c->flag[t] & FM_GWA) != 0) {
			const int *a = c->assigned + 3 * (int64_t) t;
			if (a[0] == -1 && a[1] == -1 && a[2] == -1)
				c->flag[t] = (unsigned char) ((c->flag[t] & ~FM_ORIENT) | (grp->orient ? FM_ORIENT : 0));
		}
		if (((c->flag[t] & FM_ORIENT) != 0) != grp->orient) continue;
		s->corners[grp->count] = 3 * t + k;
		s->members[grp->count++] = t;
		*slot = grp->id;
		{
			const int nl = c->neighbor[3 * (int64_t) t + k], nr = c->neighbor[3 * (int64_t) t + (k > 0 ? k - 1 : 2)];
			if (nr >= 0) s->stack[top++] = nr;
			if (nl >= 0) s->stack[top++] = nl;
		}
	}
}

static int dirty_groups(Ctx *c)
{
	Scratch s;
	int64_t corner;
	int id = 0;
	if (!scratch_init(&s, c->max_fan)) { scratch_free(&s); return 0; }
	for (corner = 0; corner < 3 * (int64_t) c->good; corner++) {
		const int g = (int) (corner / 3), v = c->tv[corner];
		DirtyGroup grp;
		if (!c->dirty[v] || (c->flag[g] & FM_GWA) != 0 || c->assigned[corner] != -1) continue;
		grp.id = id++; grp.v = v; grp.orient = (c->flag[g] & FM_ORIENT) != 0; grp.count = 0;
		/* Build4RuleGroups: the starting triangle, then AssignRecur on its two neighbours */
		c->assigned[corner] = grp.id;
		s.corners[grp.count] = (int) corner;
		s.members[grp.count++] = g;
		{
			const int k = (int) (corner % 3);
			const int nl = c->neighbor[3 * (int64_t) g + k], nr = c->neighbor[3 * (int64_t) g + (k > 0 ? k - 1 : 2)];
			if (nl >= 0) assign_from(c, &s, nl, &grp);
			if (nr >= 0) assign_from(c, &s, nr, &grp);
		}
		group_frames(c, &s, grp.count, v, grp.orient);
	}
	scratch_free(&s);
	for (corner = 0; corner < 3 * (int64_t) c->good; corner++)  /* corners no group reached */
		if (c->dirty[c->tv[corner]] && c->assigned[corner] == -1)
			write_default(c, 3 * (int64_t) c->face_of_good[corner / 3] + corner % 3);
	return 1;
}

/* DegenEpilogue: a degenerate triangle's corner copies the frame of the first good
 * corner with its welded id, where there is one */
static void task_degenerate(void *vctx, int tid, int n)
{
	Ctx *c = (Ctx *) vctx;
	const int64_t lo = share_lo(c->faces, tid, n), hi = share_lo(c->faces, tid + 1, n);
	int64_t f;
	int k;
	for (f = lo; f < hi; f++) {
		if (c->good_of_face[f] >= 0) continue;
		for (k = 0; k < 3; k++) {
			const int64_t corner = 3 * f + k;
			const int v = c->rep[corner];
			if (c->good > 0 && c->fan_start[v + 1] > c->fan_start[v]) {
				const int src = c->fan[c->fan_start[v]];
				const int64_t from = 3 * (int64_t) c->face_of_good[src / 3] + src % 3;
				c->tangent[3 * corner + 0] = c->tangent[3 * from + 0];
				c->tangent[3 * corner + 1] = c->tangent[3 * from + 1];
				c->tangent[3 * corner + 2] = c->tangent[3 * from + 2];
				c->sign[corner] = c->sign[from];
			} else write_default(c, corner);
		}
	}
}

static int any_failed(Ctx *c)
{
	int t, bad = 0;
	for (t = 0; t < c->threads; t++) { bad |= c->failed[t]; c->failed[t] = 0; }
	return bad;
}

/* split [0, total) of a prefix-summed array `start` (size total + 1) into n parts of
 * about equal weight */
static void balanced_split(const int *start, int total, int n, int *split)
{
	int t, at = 0;
	const int64_t weight = start[total];
	split[0] = 0;
	for (t = 1; t < n; t++) {
		const int64_t want = weight * t / n;
		while (at < total && start[at] < want) at++;
		split[t] = at;
	}
	split[n] = total;
}

static void free_ctx(Ctx *c)
{
	free(c->cell); free(c->cell_count); free(c->table); free(c->rep); free(c->good_count);
	free(c->good_of_face); free(c->face_of_good); free(c->tv); free(c->tri_ot); free(c->flag);
	free(c->fan_start); free(c->fan); free(c->neighbor); free(c->dirty);
}

int bakecli_mikk_fast(int faces, const float *pos, const float *nrm, const float *uv,
                      float *tangent, float *sign, int pair_every_twin, int threads)
{
	Ctx c;
	int t, k, ok = 0;
#ifdef FM_TIMING
	double fm_t0 = fm_now();
#endif
	if (faces <= 0) return 1;
	memset(&c, 0, sizeof(c));
	if (threads < 1) threads = 1;
	if (threads > FM_MAX_THREADS) threads = FM_MAX_THREADS;
	if ((int64_t) faces < 4096 * (int64_t) threads) threads = 1 + faces / 4096;
	if (threads > FM_MAX_THREADS) threads = FM_MAX_THREADS;
	c.faces = faces; c.corners = 3 * faces; c.threads = threads;
	c.pair_every_twin = pair_every_twin != 0;
	c.pos = pos; c.nrm = nrm; c.uv = uv; c.tangent = tangent; c.sign = sign;
	c.thres_cos = (float) cos((180.0f * (float) M_PI) / 180.0f);

	/* weld */
	run_parallel(task_bbox, &c, threads);
	FM_MARK("bbox");
	if (any_failed(&c)) return 2;
	{
		float mn[3], mx[3];
		V3 dim;
		for (k = 0; k < 3; k++) { mn[k] = c.bmin[0][k]; mx[k] = c.bmax[0][k]; }
		for (t = 1; t < threads; t++) {
			if (share_lo(c.corners, t, threads) >= share_lo(c.corners, t + 1, threads)) continue;
			for (k = 0; k < 3; k++) {
				if (mn[k] > c.bmin[t][k]) mn[k] = c.bmin[t][k];
				if (mx[k] < c.bmax[t][k]) mx[k] = c.bmax[t][k];
			}
		}
		dim.x = mx[0] - mn[0]; dim.y = mx[1] - mn[1]; dim.z = mx[2] - mn[2];
		c.channel = 0; c.fmin = mn[0]; c.fmax = mx[0];
		if (dim.y > dim.x && dim.y > dim.z) { c.channel = 1; c.fmin = mn[1]; c.fmax = mx[1]; }
		else if (dim.z > dim.x) { c.channel = 2; c.fmin = mn[2]; c.fmax = mx[2]; }
	}
	c.cell = (unsigned short *) big_alloc(sizeof(unsigned short) * (size_t) c.corners);
	c.cell_count = (int *) malloc(sizeof(int) * FM_CELLS * (size_t) threads);
	c.table = (int *) big_alloc(sizeof(int) * (size_t) c.corners);
	c.rep = (int *) big_alloc(sizeof(int) * (size_t) c.corners);
	if (!c.cell || !c.cell_count || !c.table || !c.rep) goto done;
	run_parallel(task_cells, &c, threads);
	FM_MARK("cells");
	{
		int at = 0;
		for (k = 0; k < FM_CELLS; k++) {
			c.cell_start[k] = at;
			for (t = 0; t < threads; t++) {
				const int count = c.cell_count[t * FM_CELLS + k];
				c.cell_count[t * FM_CELLS + k] = at;
				at += count;
			}
		}
		c.cell_start[FM_CELLS] = at;
	}
	run_parallel(task_scatter, &c, threads);
	FM_MARK("scatter");
	free(c.cell); c.cell = NULL;
	balanced_split(c.cell_start, FM_CELLS, threads, c.cell_split);
	run_parallel(task_weld, &c, threads);
	FM_MARK("weld");
	if (any_failed(&c)) goto done;  /* c.table is kept: pair_last_run reuses it */

	/* triangles */
	c.good_count = (int *) malloc(sizeof(int) * (size_t) threads);
	c.good_of_face = (int *) big_alloc(sizeof(int) * (size_t) faces);
	if (!c.good_count || !c.good_of_face) goto done;
	run_parallel(task_count_good, &c, threads);
	FM_MARK("good");
	for (t = 0; t < threads; t++) c.good += c.good_count[t];
	c.degenerate = faces - c.good;
	c.face_of_good = (int *) big_alloc(sizeof(int) * (size_t) (c.good + 1));
	c.tv = (int *) big_alloc(sizeof(int) * 3 * (size_t) (c.good + 1));
	c.tri_ot = (float *) big_alloc(sizeof(float) * 3 * (size_t) (c.good + 1));
	c.flag = (unsigned char *) big_alloc((size_t) (c.good + 1));
	c.neighbor = (int *) big_alloc(sizeof(int) * 3 * (size_t) (c.good + 1));
	c.assigned = c.table;  /* free after pairing: 3 * faces >= 3 * good entries */
	c.fan_start = (int *) big_alloc(sizeof(int) * ((size_t) c.corners + 1));
	c.fan = (int *) big_alloc(sizeof(int) * 3 * (size_t) (c.good + 1));
	c.dirty = (unsigned char *) big_alloc((size_t) c.corners);
	if (!c.face_of_good || !c.tv || !c.tri_ot || !c.flag || !c.neighbor || !c.assigned
	    || !c.fan_start || !c.fan || !c.dirty) goto done;
	run_parallel(task_triangles, &c, threads);
	FM_MARK("tris");
	c.last_key = -1;
	for (t = 0; t < threads; t++) {
		c.gwa += c.part_gwa[t];
		if (c.last_key < c.part_last[t]) c.last_key = c.part_last[t];
	}

	/* fans */
	run_parallel(task_fan_count, &c, threads);
	FM_MARK("fancount");
	for (t = 0; t < threads; t++) {  /* prefix sums, range after range */
		const int lo = (int) share_lo(c.corners, t, threads), hi = (int) share_lo(c.corners, t + 1, threads);
		int i, at = t == 0 ? 0 : c.fan_start[lo];
		for (i = lo; i < hi; i++) { at += c.fan_start[i + 1]; c.fan_start[i + 1] = at; }
	}
	c.fan_start[0] = 0;
	run_parallel(task_fan_place, &c, threads);
	FM_MARK("fanplace");
	if (any_failed(&c)) goto done;
	for (t = 0; t < threads; t++) if (c.max_fan < c.part_max_fan[t]) c.max_fan = c.part_max_fan[t];
	balanced_split(c.fan_start, c.corners, threads, c.id_split);

	/* pairing, groups, frames */
	if (c.good > 0) {
		run_parallel(task_pair, &c, threads);
		FM_MARK("pair");
		if (any_failed(&c)) goto done;
		if (!c.pair_every_twin && !pair_last_run(&c, c.table)) goto done;
		FM_MARK("lastrun");
		run_parallel(task_groups, &c, threads);
		FM_MARK("groups");
		if (any_failed(&c)) goto done;
		if (c.gwa && !dirty_groups(&c)) goto done;
	}
	run_parallel(task_degenerate, &c, threads);
	FM_MARK("degen");
	ok = 1;
done:
	free_ctx(&c);
	FM_MARK("free");
	return ok;
}
