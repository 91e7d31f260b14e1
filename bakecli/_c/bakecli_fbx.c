/* bakecli_fbx.c: a flat-array front end to ufbx (ufbx/ufbx.c) for bakecli.mesh.fbx,
 * which loads it with ctypes. Written for bakecli (same terms as ufbx: MIT or public
 * domain, ufbx/LICENSE).
 *
 * bakecli_fbx_load reads a file into a ufbx scene under a memory limit, converted to
 * right-handed +Y up metres (ufbx's space conversion, applied to the root transform);
 * the scene's mesh nodes are then numbered 0 .. bakecli_fbx_meshes() - 1 (an instanced
 * mesh once per node). For one of them bakecli_fbx_info gives its counts, names and
 * geometry-to-world matrix, and bakecli_fbx_fill copies its per-corner layers, in the
 * mesh's own (geometry) space, into arrays the caller allocated from those counts. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include "ufbx/ufbx.h"

#ifndef BAKECLI_FBX_KEY
#define BAKECLI_FBX_KEY "unknown"
#endif

const char *bakecli_fbx_key(void) { return BAKECLI_FBX_KEY; }

/* What a scene holds beside its meshes (for the reader's warnings) and its units. */
typedef struct {
	int64_t meshes, animated_stacks, skins, blend_shapes, nurbs, file_up_axis;
	double file_unit_meters;
} FbxScene;

/* One mesh node: its counts, and where its points go (p @ A + t, row vectors: a[0..8] is A
 * row by row, a[9..11] is t). */
typedef struct {
	int64_t points, corners, faces, has_normals, uv_sets, color_sets, materials;
	int64_t point_faces, line_faces;
	double a[12];
} FbxMesh;

void bakecli_fbx_free(void *scene) { ufbx_free_scene((ufbx_scene *) scene); }

/* The scene of `path`, or NULL with a one-line reason in `error`. */
void *bakecli_fbx_load(const char *path, int64_t memory_limit, char *error, int64_t size)
{
	ufbx_load_opts opts;
	ufbx_error err;
	ufbx_scene *scene;
	memset(&opts, 0, sizeof opts);
	opts.load_external_files = false;
	/* embedded textures are kept: a material's texture may live only there (within the
	 * memory limit below, like the rest of the file) */
	opts.ignore_embedded = false;
	opts.target_axes = ufbx_axes_right_handed_y_up;
	opts.target_unit_meters = 1.0;
	opts.space_conversion = UFBX_SPACE_CONVERSION_TRANSFORM_ROOT;
	opts.index_error_handling = UFBX_INDEX_ERROR_HANDLING_ABORT_LOADING;
	opts.file_format = UFBX_FILE_FORMAT_FBX;  /* an OBJ or MTL named .fbx is not read as one */
	opts.no_format_from_content = true;
	opts.no_format_from_extension = true;
	opts.temp_allocator.memory_limit = (size_t) memory_limit;
	opts.result_allocator.memory_limit = (size_t) memory_limit;
	scene = ufbx_load_file(path, &opts, &err);
	if (!scene && size > 0) {
		/* ufbx describes many errors only as "Failed to load": the innermost failed
		 * check (the error stack) says which part of the file was wrong */
		const char *inner = err.stack_size ? err.stack[0].function.data : "";
		int unknown = err.type == UFBX_ERROR_UNKNOWN;
		const char *what = err.type == UFBX_ERROR_MEMORY_LIMIT
		                   ? "its arrays need more memory than a file of its size can hold"
		                   : err.type == UFBX_ERROR_TRUNCATED_FILE ? "truncated file"
		                   : err.type == UFBX_ERROR_BAD_INDEX || (unknown && strstr(inner, "indices"))
		                   ? "a polygon index outside the vertices"
		                   : unknown && (strstr(inner, "binary") || strstr(inner, "inflate"))
		                   ? "corrupt binary data: truncated or damaged"
		                   : unknown && strstr(inner, "ascii") ? "malformed ASCII FBX"
		                   : err.description.data;
		if (err.info_length > 0 && err.type != UFBX_ERROR_MEMORY_LIMIT)
			snprintf(error, (size_t) size, "%s: %s", what, err.info);
		else if (err.type == UFBX_ERROR_UNKNOWN && err.stack_size && what == err.description.data)
			snprintf(error, (size_t) size, "%s (%s)", what, inner);
		else
			snprintf(error, (size_t) size, "%s", what);
	}
	return scene;
}

static ufbx_node *mesh_node(const ufbx_scene *scene, int64_t i)
{
	size_t k;
	for (k = 0; k < scene->nodes.count; k++) {
		ufbx_node *node = scene->nodes.data[k];
		if (node->mesh && i-- == 0)
			return node;
	}
	return NULL;
}

void bakecli_fbx_scene(const void *handle, FbxScene *out)
{
	const ufbx_scene *scene = (const ufbx_scene *) handle;
	size_t k, j;
	memset(out, 0, sizeof *out);
	for (k = 0; k < scene->nodes.count; k++)
		out->meshes += scene->nodes.data[k]->mesh != NULL;
	for (k = 0; k < scene->anim_stacks.count; k++) {
		const ufbx_anim_stack *stack = scene->anim_stacks.data[k];
		int animated = 0;
		for (j = 0; j < stack->layers.count; j++)
			animated |= stack->layers.data[j]->anim_values.count > 0;
		out->animated_stacks += animated;
	}
	out->skins = (int64_t) scene->skin_deformers.count;
	out->blend_shapes = (int64_t) scene->blend_deformers.count;
	out->nurbs = (int64_t) (scene->nurbs_curves.count + scene->nurbs_surfaces.count
	                        + scene->line_curves.count);
	out->file_up_axis = (int64_t) scene->settings.axes.up;
	out->file_unit_meters = scene->settings.unit_meters;
}

/* Mesh node i's counts and matrix; 0 when there is no such node. */
int bakecli_fbx_info(const void *handle, int64_t i, FbxMesh *out)
{
	const ufbx_node *node = mesh_node((const ufbx_scene *) handle, i);
	const ufbx_mesh *mesh;
	const ufbx_matrix *m;
	int r;
	if (!node)
		return 0;
	mesh = node->mesh;
	m = &node->geometry_to_world;
	out->points = (int64_t) mesh->vertex_position.values.count;
	out->corners = (int64_t) mesh->num_indices;
	out->faces = (int64_t) mesh->num_faces;
	out->has_normals = mesh->vertex_normal.exists;
	out->uv_sets = (int64_t) mesh->uv_sets.count;
	out->color_sets = (int64_t) mesh->color_sets.count;
	out->materials = (int64_t) (node->materials.count ? node->materials.count
	                                                   : mesh->materials.count);
	out->point_faces = (int64_t) mesh->num_point_faces;
	out->line_faces = (int64_t) mesh->num_line_faces;
	for (r = 0; r < 3; r++) {  /* row r of A: the image of axis r */
		out->a[3 * r + 0] = m->cols[r].x;
		out->a[3 * r + 1] = m->cols[r].y;
		out->a[3 * r + 2] = m->cols[r].z;
	}
	out->a[9] = m->cols[3].x;
	out->a[10] = m->cols[3].y;
	out->a[11] = m->cols[3].z;
	return 1;
}

/* Material k's file texture of mesh node i's material list: slot 0 its base colour
 * (PBR base colour, else the FBX diffuse colour), 1 its normal map (PBR, else FBX); NULL
 * for none, a disabled one, or one that is not a file (layered, procedural). */
static const ufbx_texture *material_texture(const ufbx_node *node, int64_t k, int slot)
{
	const ufbx_material_list *list = node->materials.count ? &node->materials
	                                                       : &node->mesh->materials;
	const ufbx_material *m;
	const ufbx_material_map *pbr, *fbx;
	const ufbx_texture *tex;
	if (k < 0 || (size_t) k >= list->count || !list->data[k])
		return NULL;
	m = list->data[k];
	pbr = slot == 0 ? &m->pbr.base_color : &m->pbr.normal_map;
	fbx = slot == 0 ? &m->fbx.diffuse_color : &m->fbx.normal_map;
	tex = pbr->texture && pbr->texture_enabled ? pbr->texture
	      : (fbx->texture && fbx->texture_enabled ? fbx->texture : NULL);
	return tex && tex->type == UFBX_TEXTURE_FILE ? tex : NULL;
}

/* The embedded content of material k's texture in `slot` (`material_texture`) of mesh
 * node i: its bytes (owned by the scene) and their count in *size; NULL and 0 for none. */
const void *bakecli_fbx_texture_content(const void *handle, int64_t i, int64_t k, int slot,
                                        int64_t *size)
{
	const ufbx_node *node = mesh_node((const ufbx_scene *) handle, i);
	const ufbx_texture *tex = node ? material_texture(node, k, slot) : NULL;
	*size = 0;
	if (!tex || !tex->content.data || !tex->content.size)
		return NULL;
	*size = (int64_t) tex->content.size;
	return tex->content.data;
}

/* Names, NUL-terminated UTF-8, owned by the scene: what 0 node, 1 UV set k, 2 material k,
 * 3 colour set k of mesh node i; 4 / 5 the relative / absolute file name of material k's
 * base colour texture, 6 / 7 of its normal map (`material_texture`); NULL when there is
 * none. */
const char *bakecli_fbx_name(const void *handle, int64_t i, int what, int64_t k)
{
	const ufbx_node *node = mesh_node((const ufbx_scene *) handle, i);
	const ufbx_mesh *mesh;
	if (!node)
		return NULL;
	mesh = node->mesh;
	if (what == 0)
		return node->name.data;
	if (what == 1)
		return k >= 0 && (size_t) k < mesh->uv_sets.count ? mesh->uv_sets.data[k].name.data
		                                                    : NULL;
	if (what == 2) {
		const ufbx_material_list *list = node->materials.count ? &node->materials
		                                                       : &mesh->materials;
		return k >= 0 && (size_t) k < list->count && list->data[k] ? list->data[k]->name.data
		                                                           : NULL;
	}
	if (what == 3)
		return k >= 0 && (size_t) k < mesh->color_sets.count
		       ? mesh->color_sets.data[k].name.data : NULL;
	if (what >= 4 && what <= 7) {
		const ufbx_texture *tex = material_texture(node, k, what >= 6);
		if (!tex)
			return NULL;
		return (what % 2 == 0 ? tex->relative_filename : tex->absolute_filename).data;
	}
	return NULL;
}

/* Mesh node i's layers, in its geometry space: points (points x 3), per corner the
 * point index, normal (x 3), UV of set `uv_set` (x 2) and colour of colour set 0 (x 4),
 * per face its corner count, first corner and material (where the arrays are not NULL).
 * 0 when there is no such node or a layer it is asked for is missing. */
int bakecli_fbx_fill(const void *handle, int64_t i, int64_t uv_set, double *points,
                     int64_t *corner_point, double *normals, double *uvs, double *colors,
                     int64_t *face_count, int64_t *face_begin, int32_t *face_material)
{
	const ufbx_node *node = mesh_node((const ufbx_scene *) handle, i);
	const ufbx_mesh *mesh;
	size_t c, f, n;
	if (!node)
		return 0;
	mesh = node->mesh;
	n = mesh->num_indices;
	for (c = 0; c < mesh->vertex_position.values.count; c++) {
		ufbx_vec3 v = mesh->vertex_position.values.data[c];
		points[3 * c] = v.x;
		points[3 * c + 1] = v.y;
		points[3 * c + 2] = v.z;
	}
	for (c = 0; c < n; c++)
		corner_point[c] = mesh->vertex_position.indices.data[c];
	if (normals) {
		if (!mesh->vertex_normal.exists)
			return 0;
		for (c = 0; c < n; c++) {
			ufbx_vec3 v = ufbx_get_vertex_vec3(&mesh->vertex_normal, c);
			normals[3 * c] = v.x;
			normals[3 * c + 1] = v.y;
			normals[3 * c + 2] = v.z;
		}
	}
	if (uvs) {
		const ufbx_vertex_vec2 *uv;
		if (uv_set < 0 || (size_t) uv_set >= mesh->uv_sets.count)
			return 0;
		uv = &mesh->uv_sets.data[uv_set].vertex_uv;
		for (c = 0; c < n; c++) {
			ufbx_vec2 v = ufbx_get_vertex_vec2(uv, c);
			uvs[2 * c] = v.x;
			uvs[2 * c + 1] = v.y;
		}
	}
	if (colors) {
		const ufbx_vertex_vec4 *col;
		if (mesh->color_sets.count == 0)
			return 0;
		col = &mesh->color_sets.data[0].vertex_color;
		for (c = 0; c < n; c++) {
			ufbx_vec4 v = ufbx_get_vertex_vec4(col, c);
			colors[4 * c] = v.x;
			colors[4 * c + 1] = v.y;
			colors[4 * c + 2] = v.z;
			colors[4 * c + 3] = v.w;
		}
	}
	for (f = 0; f < mesh->num_faces; f++) {
		face_count[f] = mesh->faces.data[f].num_indices;
		face_begin[f] = mesh->faces.data[f].index_begin;
		if (face_material)
			face_material[f] = mesh->face_material.count == mesh->num_faces
			                   ? (int32_t) mesh->face_material.data[f] : 0;
	}
	return 1;
}
