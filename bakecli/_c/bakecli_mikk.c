/* bakecli_mikk.c: a flat-array front end to mikktspace.c for bakecli.tangents, which
 * loads it with ctypes. Triangles only: corner 3*f + k of the arrays is vertex k of face
 * f; positions and normals are 3 floats per corner, texture coordinates 2.
 * genTangSpacePairing (genTangSpaceDefault's 180 degree threshold) writes a unit tangent
 * (3 floats) and the bitangent sign (1 float) per corner. Written for bakecli (same zlib
 * terms as mikktspace.c). */
#include "mikktspace.h"

/* The build's key (bakecli/_c/build.py: a hash of these sources and the compiler
 * flags), so that a library built from other sources is never used. */
#ifndef BAKECLI_MIKK_KEY
#define BAKECLI_MIKK_KEY "unknown"
#endif

const char *bakecli_mikk_key(void) { return BAKECLI_MIKK_KEY; }

typedef struct {
	int faces;
	const float *pos, *nrm, *uv;
	float *tangent, *sign;
} FlatMesh;

static const FlatMesh *mesh_of(const SMikkTSpaceContext *ctx)
{
	return (const FlatMesh *) ctx->m_pUserData;
}

static int num_faces(const SMikkTSpaceContext *ctx) { return mesh_of(ctx)->faces; }

static int num_vertices_of_face(const SMikkTSpaceContext *ctx, const int face)
{
	(void) ctx; (void) face;
	return 3;
}

static void get_position(const SMikkTSpaceContext *ctx, float out[], const int face, const int vert)
{
	const float *p = mesh_of(ctx)->pos + 3 * (3 * face + vert);
	out[0] = p[0]; out[1] = p[1]; out[2] = p[2];
}

static void get_normal(const SMikkTSpaceContext *ctx, float out[], const int face, const int vert)
{
	const float *n = mesh_of(ctx)->nrm + 3 * (3 * face + vert);
	out[0] = n[0]; out[1] = n[1]; out[2] = n[2];
}

static void get_texcoord(const SMikkTSpaceContext *ctx, float out[], const int face, const int vert)
{
	const float *t = mesh_of(ctx)->uv + 2 * (3 * face + vert);
	out[0] = t[0]; out[1] = t[1];
}

static void set_tspace_basic(const SMikkTSpaceContext *ctx, const float tangent[], const float sign,
                             const int face, const int vert)
{
	const FlatMesh *m = mesh_of(ctx);
	const int corner = 3 * face + vert;
	m->tangent[3 * corner + 0] = tangent[0];
	m->tangent[3 * corner + 1] = tangent[1];
	m->tangent[3 * corner + 2] = tangent[2];
	m->sign[corner] = sign;
}

/* Returns 1 on success, 0 when genTangSpace fails (no triangles, out of memory).
 * pair_every_twin: 0 for mikktspace.c's own edge pairing (genTangSpaceDefault), 1 to
 * pair every twin edge (Blender's pairing; genTangSpacePairing in mikktspace.c). */
int bakecli_mikk_tangents(int faces, const float *pos, const float *nrm, const float *uv,
                          float *tangent, float *sign, int pair_every_twin)
{
	SMikkTSpaceInterface iface = {0};
	SMikkTSpaceContext ctx = {0};
	FlatMesh mesh = {faces, pos, nrm, uv, tangent, sign};
	iface.m_getNumFaces = num_faces;
	iface.m_getNumVerticesOfFace = num_vertices_of_face;
	iface.m_getPosition = get_position;
	iface.m_getNormal = get_normal;
	iface.m_getTexCoord = get_texcoord;
	iface.m_setTSpaceBasic = set_tspace_basic;
	ctx.m_pInterface = &iface;
	ctx.m_pUserData = &mesh;
	return genTangSpacePairing(&ctx, 180.0f, pair_every_twin != 0) ? 1 : 0;
}
