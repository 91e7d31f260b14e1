/* bakecli_weld.c: rows of doubles welded by their bytes, for bakecli.mesh.polygons.weld
 * (called through ctypes). Written for bakecli (same zlib terms as mikktspace.c).
 *
 * One pass over the rows with an open-addressing hash table: a row equal, byte for
 * byte, to an earlier one gets that row's vertex; any other a new vertex. Vertices are
 * numbered in order of their first row. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static uint64_t row_hash(const uint64_t *w, int64_t k)
{
	uint64_t h = 0x9E3779B97F4A7C15ULL;
	int64_t j;
	for (j = 0; j < k; j++) {
		h ^= w[j];
		h *= 0xBF58476D1CE4E5B9ULL;
		h ^= h >> 31;
	}
	return h;
}

/* vertex[i]: the vertex of row i; first[v]: the first row of vertex v. Returns the
 * number of vertices, or -1 when the table cannot be allocated. */
int64_t bakecli_weld(const double *rows, int64_t n, int64_t k, int64_t *vertex,
                     int64_t *first)
{
	const uint64_t *w = (const uint64_t *) rows;
	uint64_t size = 16, mask;
	int64_t *table, i, count = 0;
	while (size < 2 * (uint64_t) n)
		size <<= 1;
	mask = size - 1;
	table = malloc(size * sizeof *table);
	if (!table)
		return -1;
	memset(table, 0xff, size * sizeof *table);  /* -1: empty */
	for (i = 0; i < n; i++) {
		const uint64_t *row = w + i * k;
		uint64_t slot = row_hash(row, k) & mask;
		for (;;) {
			int64_t v = table[slot];
			if (v < 0) {
				table[slot] = count;
				first[count] = i;
				vertex[i] = count++;
				break;
			}
			if (memcmp(w + first[v] * k, row, (size_t) k * sizeof *row) == 0) {
				vertex[i] = v;
				break;
			}
			slot = (slot + 1) & mask;
		}
	}
	free(table);
	return count;
}
