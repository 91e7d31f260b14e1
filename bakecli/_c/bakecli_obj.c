/* bakecli_obj.c: the fast path of bakecli.mesh.meshread's Wavefront OBJ reader, called
 * through ctypes. Written for bakecli (same zlib terms as mikktspace.c).
 *
 * It reads the plain OBJ that exporters write, in two passes over the file's bytes:
 * bakecli_obj_scan(..., fill = 0) checks every line and counts what it holds, then the
 * caller allocates the arrays and bakecli_obj_scan(..., fill = 1) parses into them. Any
 * line outside the plain grammar below makes the scan decline (a code > 0 and the line's
 * number), and the caller reads the file with its Python reader, the reference this
 * path must equal bit for bit:
 *
 *   empty line | '#' comment | "v " x y z [more] | "vt " u v [w] | "vn " x y z
 *   | "f " corner corner corner [...], every corner of one form: a, a/b, a//c or a/b/c,
 *     indices written as decimal digits (1-based; no sign) within the lists
 *   | "o " | "g " | "s " | "usemtl " | "mtllib " followed by a name
 *
 * Lines end with "\n" or "\r\n"; numbers are separated by spaces or tabs; printable
 * ASCII only (no control bytes, nothing above 0x7f); no line ends in a backslash (a
 * continuation) and "usemtl " appears only at the start of a usemtl line. Every v line
 * has as many numbers as the first, every vt line too.
 *
 * Numbers: [+-] digits [. digits] [(e|E) [+-] digits] (or . digits). A number of at most
 * 19 significant digits whose mantissa is below 2^53 and whose power of ten is within
 * +-22 is one correctly rounded IEEE operation (m * 10^e or m / 10^-e, both exact
 * operands); any other goes to strtod in the C locale, also correctly rounded. Either way
 * the double is the one numpy's parser (np.fromstring, the reference's) gives. */
#define _GNU_SOURCE
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <locale.h>

/* What a scan found. The first pass fills the counts; the second checks them again. */
typedef struct {
	int64_t n_v, w_v;       /* v lines, numbers on each */
	int64_t n_vt, w_vt;     /* vt lines, numbers on each */
	int64_t n_vn;           /* vn lines (3 numbers each) */
	int64_t n_f;            /* face lines */
	int64_t n_numbers;      /* face indices in all (corners times indices per corner) */
	int64_t n_struct;       /* usemtl, o, g and s lines */
	int64_t final_newline;  /* 1 when the last byte is '\n' */
	int64_t last_is_element;/* 1 when the last line is a v, vt, vn or f line */
	int64_t line;           /* the line (1-based) where the scan declined, else 0 */
} ObjCounts;

/* The arrays of the second pass, allocated by the caller from the counts. */
typedef struct {
	double *v;              /* n_v * w_v */
	double *vt;             /* n_vt * w_vt */
	double *vn;             /* n_vn * 3 */
	int32_t *face_corners;  /* n_f: corners of each face line */
	int8_t *face_form;      /* n_f: 0 a, 1 a/b, 2 a//c, 3 a/b/c */
	int64_t *numbers;       /* n_numbers: the indices, 0-based, corner by corner */
	int8_t *struct_kind;    /* n_struct: 1 usemtl, 2 o, 3 g, 4 s */
	int64_t *struct_faces;  /* n_struct: face lines before it */
	int64_t *struct_start;  /* n_struct: byte offset of its name (after the keyword) */
	int64_t *struct_end;    /* n_struct: byte offset of its line's end (before \r\n) */
} ObjArrays;

/* Reasons for declining (the caller words them for its debug log). */
enum {
	OBJ_OK = 0, OBJ_BYTES = 1, OBJ_LINE = 2, OBJ_NUMBER = 3, OBJ_WIDTH = 4, OBJ_CORNER = 5,
	OBJ_FORMS = 6, OBJ_FEW_CORNERS = 7, OBJ_INDEX = 8, OBJ_NAME = 9, OBJ_COUNTS = 10,
	OBJ_NO_VERTICES = 11
};

static const double POW10[23] = {
	1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
	1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22
};

static int is_digit(char c) { return c >= '0' && c <= '9'; }
static int is_blank(char c) { return c == ' ' || c == '\t'; }

#ifdef __GLIBC__
static locale_t c_locale(void)
{
	static locale_t loc = (locale_t) 0;
	if (loc == (locale_t) 0)
		loc = newlocale(LC_NUMERIC_MASK, "C", (locale_t) 0);
	return loc;
}
#endif

/* strtod of the token [s, e) in the C locale; 0 when it cannot be read so. */
static int slow_double(const char *s, const char *e, double *out)
{
	char local[128], *buf = local, *end;
	size_t n = (size_t) (e - s);
	int ok = 0;
	if (n >= sizeof local && !(buf = malloc(n + 1)))
		return 0;
	memcpy(buf, s, n);
	buf[n] = 0;
#ifdef __GLIBC__
	if (c_locale() != (locale_t) 0) {
		*out = strtod_l(buf, &end, c_locale());
		ok = end == buf + n;
	}
#else
	if (localeconv()->decimal_point[0] == '.') {
		*out = strtod(buf, &end);
		ok = end == buf + n;
	}
#endif
	if (buf != local)
		free(buf);
	return ok;
}

/* One number at *pp (before `end`), ended by a blank or `end`; advances *pp past it. */
static int parse_double(const char **pp, const char *end, double *out, int fill)
{
	const char *s = *pp, *p = s;
	uint64_t m = 0;
	int neg = 0, sig = 0, digits = 0, long_ = 0;
	int exp10 = 0;
	if (p < end && (*p == '+' || *p == '-')) {
		neg = *p == '-';
		p++;
	}
	for (; p < end && is_digit(*p); p++, digits++) {
		if (m == 0 && *p == '0')
			continue;
		if (sig < 19) {
			m = m * 10 + (uint64_t) (*p - '0');
			sig++;
		} else {
			exp10++;
			long_ = 1;
		}
	}
	if (p < end && *p == '.') {
		p++;
		for (; p < end && is_digit(*p); p++, digits++) {
			if (m == 0 && *p == '0') {
				exp10--;
				continue;
			}
			if (sig < 19) {
				m = m * 10 + (uint64_t) (*p - '0');
				sig++;
				exp10--;
			} else {
				long_ = 1;
			}
		}
	}
	if (digits == 0)
		return 0;
	if (p < end && (*p == 'e' || *p == 'E')) {
		int eneg = 0, e = 0, edigits = 0;
		p++;
		if (p < end && (*p == '+' || *p == '-')) {
			eneg = *p == '-';
			p++;
		}
		for (; p < end && is_digit(*p); p++, edigits++)
			if (e < 100000)
				e = e * 10 + (*p - '0');
		if (edigits == 0)
			return 0;
		exp10 += eneg ? -e : e;
	}
	if (p < end && !is_blank(*p))
		return 0;
	*pp = p;
	if (!fill)
		return 1;
	if (m == 0) {
		*out = neg ? -0.0 : 0.0;
		return 1;
	}
	if (!long_ && m <= (1ULL << 53) && exp10 >= -22 && exp10 <= 22) {
		double v = (double) m;
		v = exp10 < 0 ? v / POW10[-exp10] : v * POW10[exp10];
		*out = neg ? -v : v;
		return 1;
	}
	return slow_double(s, p, out);
}

/* A face index: decimal digits (at most 15), ended by '/', a blank or `end`. */
static int parse_index(const char **pp, const char *end, int64_t *out)
{
	const char *p = *pp;
	int64_t v = 0;
	int n = 0;
	for (; p < end && is_digit(*p); p++, n++) {
		if (n >= 15)
			return 0;
		v = v * 10 + (*p - '0');
	}
	if (n == 0 || v == 0)
		return 0;
	*pp = p;
	*out = v;
	return 1;
}

/* The numbers of a v, vt or vn line from p to end; their count, or -1 when one is not a
 * number. Written to out (when fill) up to `room` of them. */
static int64_t parse_row(const char *p, const char *end, double *out, int64_t room, int fill)
{
	int64_t n = 0;
	for (;;) {
		double value = 0.0;
		while (p < end && is_blank(*p))
			p++;
		if (p >= end)
			return n;
		if (!parse_double(&p, end, &value, fill))
			return -1;
		if (fill && n < room)
			out[n] = value;
		n++;
	}
}

/* Whether [p, end) is printable ASCII or tabs, without "usemtl " unless `allow_usemtl`
 * (the reference splits its faces before every "usemtl " wherever it occurs). */
static int plain_text(const char *p, const char *end, int allow_usemtl)
{
	const char *q;
	for (q = p; q < end; q++)
		if (!((*q >= 0x20 && *q < 0x7f) || *q == '\t'))
			return 0;
	if (!allow_usemtl)
		for (q = p; q + 7 <= end; q++)
			if (*q == 'u' && memcmp(q, "usemtl ", 7) == 0)
				return 0;
	return 1;
}

static int keyword(const char *p, const char *end, const char *word, size_t n)
{
	return (size_t) (end - p) > n && memcmp(p, word, n) == 0 && p[n] == ' ';
}

/* Check (fill = 0) or read (fill = 1) the OBJ in data[0, size). Returns OBJ_OK or the
 * reason it declines, with counts->line the line. */
int bakecli_obj_scan(const char *data, int64_t size, ObjCounts *counts, ObjArrays *out,
                     int fill)
{
	const char *p = data, *stop = data + size;
	int64_t line = 0, n_v = 0, n_vt = 0, n_vn = 0, n_f = 0, n_num = 0, n_struct = 0;
	int64_t w_v = fill ? counts->w_v : -1, w_vt = fill ? counts->w_vt : -1;
	int last_element = 0;
	while (p < stop) {
		const char *nl = memchr(p, '\n', (size_t) (stop - p));
		const char *eol = nl ? nl : stop, *end = eol;
		line++;
		counts->line = line;
		if (end > p && end[-1] == '\r')
			end--;
		last_element = 0;
		if (end > p && end[-1] == '\\')
			return OBJ_LINE;  /* a continuation */
		if (end == p) {
			/* an empty line */
		} else if (*p == '#') {
			if (!plain_text(p, end, 0))
				return OBJ_BYTES;
		} else if (p[0] == 'v' && end - p > 1 && p[1] == ' ') {
			double *row = fill ? out->v + n_v * w_v : NULL;
			int64_t n = parse_row(p + 2, end, row, w_v, fill);
			if (n < 0)
				return OBJ_NUMBER;
			if (w_v < 0)
				w_v = n;
			if (n != w_v || n < 3)
				return OBJ_WIDTH;
			n_v++;
			last_element = 1;
		} else if (p[0] == 'v' && end - p > 2 && p[1] == 't' && p[2] == ' ') {
			double *row = fill ? out->vt + n_vt * w_vt : NULL;
			int64_t n = parse_row(p + 3, end, row, w_vt, fill);
			if (n < 0)
				return OBJ_NUMBER;
			if (w_vt < 0)
				w_vt = n;
			if (n != w_vt || n < 2)
				return OBJ_WIDTH;
			n_vt++;
			last_element = 1;
		} else if (p[0] == 'v' && end - p > 2 && p[1] == 'n' && p[2] == ' ') {
			double *row = fill ? out->vn + n_vn * 3 : NULL;
			if (parse_row(p + 3, end, row, 3, fill) != 3)
				return OBJ_WIDTH;
			n_vn++;
			last_element = 1;
		} else if (p[0] == 'f' && end - p > 1 && p[1] == ' ') {
			const char *q = p + 2;
			int form = -1, corners = 0;
			for (;;) {
				int64_t a = 0, b = 0, c = 0, per;
				int this_form = 0;
				while (q < end && is_blank(*q))
					q++;
				if (q >= end)
					break;
				if (!parse_index(&q, end, &a))
					return OBJ_CORNER;
				if (q < end && *q == '/') {
					q++;
					if (q < end && *q == '/') {
						q++;
						if (!parse_index(&q, end, &c))
							return OBJ_CORNER;
						this_form = 2;
					} else {
						if (!parse_index(&q, end, &b))
							return OBJ_CORNER;
						this_form = 1;
						if (q < end && *q == '/') {
							q++;
							if (!parse_index(&q, end, &c))
								return OBJ_CORNER;
							this_form = 3;
						}
					}
				}
				if (q < end && !is_blank(*q))
					return OBJ_CORNER;
				if (form < 0)
					form = this_form;
				if (this_form != form)
					return OBJ_FORMS;
				per = 1 + (this_form == 1 || this_form == 2) + 2 * (this_form == 3);
				if (fill) {
					int64_t *o = out->numbers + n_num;
					if (n_num + per > counts->n_numbers)
						return OBJ_COUNTS;
					if (a > counts->n_v || b > counts->n_vt || c > counts->n_vn)
						return OBJ_INDEX;
					*o++ = a - 1;
					if (this_form == 1 || this_form == 3)
						*o++ = b - 1;
					if (this_form >= 2)
						*o++ = c - 1;
				}
				n_num += per;
				corners++;
			}
			if (corners < 3)
				return OBJ_FEW_CORNERS;
			if (fill) {
				out->face_corners[n_f] = corners;
				out->face_form[n_f] = (int8_t) form;
			}
			n_f++;
			last_element = 1;
		} else {
			int kind = keyword(p, end, "usemtl", 6) ? 1 : keyword(p, end, "o", 1) ? 2
			           : keyword(p, end, "g", 1) ? 3 : keyword(p, end, "s", 1) ? 4
			           : keyword(p, end, "mtllib", 6) ? 5 : 0;
			size_t skip = kind == 1 || kind == 5 ? 7 : 2;
			if (kind == 0)
				return OBJ_LINE;
			if (!plain_text(p + skip, end, 0))
				return OBJ_NAME;
			if (kind != 5) {
				if (fill) {
					out->struct_kind[n_struct] = (int8_t) kind;
					out->struct_faces[n_struct] = n_f;
					out->struct_start[n_struct] = (p + skip) - data;
					out->struct_end[n_struct] = end - data;
				}
				n_struct++;
			}
		}
		p = nl ? nl + 1 : stop;
	}
	if (fill && (n_v != counts->n_v || n_vt != counts->n_vt || n_vn != counts->n_vn
	             || n_f != counts->n_f || n_num != counts->n_numbers
	             || n_struct != counts->n_struct))
		return OBJ_COUNTS;
	counts->line = 0;
	if (n_v == 0)
		return OBJ_NO_VERTICES;
	counts->n_v = n_v;
	counts->w_v = w_v;
	counts->n_vt = n_vt;
	counts->w_vt = w_vt < 0 ? 0 : w_vt;
	counts->n_vn = n_vn;
	counts->n_f = n_f;
	counts->n_numbers = n_num;
	counts->n_struct = n_struct;
	counts->final_newline = size > 0 && data[size - 1] == '\n';
	counts->last_is_element = last_element;
	return OBJ_OK;
}
