/*
 * evaluators._jsonl: a strict reader for the predictions rows of a JSON Lines file, straight
 * into arrow buffers.
 *
 * It reads one shape only: every line one JSON object whose keys are among sample_id (a string),
 * box (an array of exactly 4 numbers, or null), score (a number or null) and object_id,
 * raw_output, reasoning, error, fallback (strings or null), each key at most once, sample_id and
 * box always present. Anything else -- another key, another type, a blank line, a duplicate key,
 * a key written with an escape, a lone surrogate, invalid UTF-8, anything that is not JSON
 * (RFC 8259) -- makes parse() return None, and the caller reads the file the general way (arrow,
 * then record by record for the message). So it never accepts what the general reader refuses
 * and never reads a value differently:
 *   - numbers follow JSON's grammar exactly (no '+1', '.5', '1.', '01', NaN or Infinity);
 *   - a number with at most 2^53 as its digits and a power of ten within 1e22 is converted with one
 *     IEEE multiplication or division (exact, so correctly rounded: Clinger's fast path); any
 *     other is converted by CPython's own correctly rounded PyOS_string_to_double, after the
 *     scan, with the GIL held;
 *   - an integer "-0" is 0.0, as Python's json gives int 0;
 *   - strings are decoded (all escapes, surrogate pairs) and checked to be UTF-8 as Python does.
 * The scan runs with the GIL released. Values are checked (finite, w and h > 0, ...) by the
 * caller, as for arrow's reader.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* ---- a block of malloc'd memory handed to Python through the buffer protocol ---- */

typedef struct {
    PyObject_HEAD
    char *data;
    Py_ssize_t size;
} Block;

static void block_dealloc(Block *self) {
    free(self->data);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int block_getbuffer(Block *self, Py_buffer *view, int flags) {
    return PyBuffer_FillInfo(view, (PyObject *)self, self->data ? self->data : "", self->size, 1, flags);
}

static PyBufferProcs block_as_buffer = {(getbufferproc)block_getbuffer, NULL};

static PyTypeObject BlockType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "evaluators._jsonl.Block",
    .tp_basicsize = sizeof(Block),
    .tp_dealloc = (destructor)block_dealloc,
    .tp_as_buffer = &block_as_buffer,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Read-only memory holding one arrow buffer.",
};

/* ---- growable buffers ---- */

typedef struct {
    char *data;
    size_t len, cap;
} Buf;

static int buf_reserve(Buf *b, size_t extra) {
    if (b->len + extra <= b->cap) return 0;
    size_t cap = b->cap ? b->cap : 1 << 16;
    while (cap < b->len + extra) cap *= 2;
    char *p = realloc(b->data, cap);
    if (!p) return -1;
    b->data = p;
    b->cap = cap;
    return 0;
}

static inline int buf_put(Buf *b, const void *src, size_t n) {
    if (b->len + n > b->cap && buf_reserve(b, n)) return -1;
    memcpy(b->data + b->len, src, n);
    b->len += n;
    return 0;
}

static inline int put_i32(Buf *b, int32_t v) {
    if (b->len + sizeof v > b->cap && buf_reserve(b, sizeof v)) return -1;
    memcpy(b->data + b->len, &v, sizeof v);
    b->len += sizeof v;
    return 0;
}

static inline int put_f64(Buf *b, double v) {
    if (b->len + sizeof v > b->cap && buf_reserve(b, sizeof v)) return -1;
    memcpy(b->data + b->len, &v, sizeof v);
    b->len += sizeof v;
    return 0;
}

/* validity bitmap: bit i of row i, LSB first (arrow's layout) */
static inline int put_bit(Buf *b, size_t row, int valid) {
    size_t byte = row >> 3;
    if (byte >= b->len) {
        if (buf_reserve(b, byte + 1 - b->len)) return -1;
        memset(b->data + b->len, 0, byte + 1 - b->len);
        b->len = byte + 1;
    }
    if (valid) b->data[byte] |= (char)(1u << (row & 7));
    return 0;
}

/* ---- the columns ---- */

enum { K_SAMPLE_ID, K_BOX, K_SCORE, K_OBJECT_ID, K_RAW_OUTPUT, K_REASONING, K_ERROR, K_FALLBACK, N_KEYS };
static const char *KEY_NAMES[N_KEYS] = {"sample_id", "box", "score", "object_id",
                                        "raw_output", "reasoning", "error", "fallback"};
#define FIRST_STRING_FIELD K_OBJECT_ID

typedef struct {
    int present;           /* seen in some row (absent columns are left out of the result) */
    Buf offsets, data;     /* strings: int32 offsets and bytes; box: int32 list offsets and doubles */
    Buf valid;             /* validity bitmap */
    size_t nulls;
} Column;

typedef struct {
    size_t offset, length; /* the number's text in the input */
    int column;
    size_t index;          /* the double it fills: data of that column, as doubles */
} Slow;

typedef struct {
    Column col[N_KEYS];
    Buf slow;              /* Slow entries */
    size_t rows;
    int out_of_memory;
} Reader;

static void reader_free(Reader *r) {
    for (int k = 0; k < N_KEYS; k++) {
        free(r->col[k].offsets.data);
        free(r->col[k].data.data);
        free(r->col[k].valid.data);
    }
    free(r->slow.data);
}

#define IS_WS(c) ((c) == ' ' || (c) == '\t' || (c) == '\r')
#define IS_DIGIT(c) ((unsigned char)((c) - '0') < 10)

static const double POW10[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                                 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

/* A JSON number at *pp (end: the end of the line). Returns 1 when converted into *out, 2 when it
 * must be converted after the scan (its text is [start, *pp)), 0 when it is not a JSON number. */
static int scan_number(const char **pp, const char *end, double *out) {
    const char *p = *pp;
    int negative = 0, integer = 1, exact = 1;
    uint64_t mantissa = 0;
    int64_t exponent = 0;
    if (p < end && *p == '-') {
        negative = 1;
        p++;
    }
    if (p >= end) return 0;
    if (*p == '0') {
        p++;
    } else if (*p >= '1' && *p <= '9') {
        while (p < end && IS_DIGIT(*p)) {
            if (mantissa < (1ull << 53) / 10) mantissa = mantissa * 10 + (uint64_t)(*p - '0');
            else exact = 0;
            p++;
        }
    } else {
        return 0;
    }
    if (p < end && *p == '.') {
        integer = 0;
        p++;
        if (p >= end || !IS_DIGIT(*p)) return 0;
        while (p < end && IS_DIGIT(*p)) {
            if (mantissa < (1ull << 53) / 10) {
                mantissa = mantissa * 10 + (uint64_t)(*p - '0');
                exponent--;
            } else {
                exact = 0;
            }
            p++;
        }
    }
    if (p < end && (*p == 'e' || *p == 'E')) {
        integer = 0;
        p++;
        int exp_negative = 0;
        if (p < end && (*p == '+' || *p == '-')) {
            exp_negative = *p == '-';
            p++;
        }
        if (p >= end || !IS_DIGIT(*p)) return 0;
        int64_t e = 0;
        while (p < end && IS_DIGIT(*p)) {
            if (e < 100000) e = e * 10 + (*p - '0');
            p++;
        }
        exponent += exp_negative ? -e : e;
    }
    *pp = p;
    if (!exact || exponent < -22 || exponent > 22) return 2;
    double value = (double)mantissa;
    value = exponent < 0 ? value / POW10[-exponent] : value * POW10[exponent];
    if (negative && !(integer && mantissa == 0)) value = -value;
    *out = value;
    return 1;
}

static int hex4(const char *p, unsigned *out) {
    unsigned v = 0;
    for (int i = 0; i < 4; i++) {
        char c = p[i];
        v <<= 4;
        if (c >= '0' && c <= '9') v |= (unsigned)(c - '0');
        else if (c >= 'a' && c <= 'f') v |= (unsigned)(c - 'a' + 10);
        else if (c >= 'A' && c <= 'F') v |= (unsigned)(c - 'A' + 10);
        else return 0;
    }
    *out = v;
    return 1;
}

/* length of the valid UTF-8 sequence at p (lead byte >= 0x80), 0 when invalid (Unicode table 3-7) */
static int utf8_length(const unsigned char *p, const unsigned char *end) {
    unsigned char c = p[0];
    int n;
    unsigned char lo = 0x80, hi = 0xBF;
    if (c >= 0xC2 && c <= 0xDF) n = 2;
    else if (c == 0xE0) { n = 3; lo = 0xA0; }
    else if (c >= 0xE1 && c <= 0xEC) n = 3;
    else if (c == 0xED) { n = 3; hi = 0x9F; }
    else if (c >= 0xEE && c <= 0xEF) n = 3;
    else if (c == 0xF0) { n = 4; lo = 0x90; }
    else if (c >= 0xF1 && c <= 0xF3) n = 4;
    else if (c == 0xF4) { n = 4; hi = 0x8F; }
    else return 0;
    if (end - p < n) return 0;
    if (p[1] < lo || p[1] > hi) return 0;
    for (int i = 2; i < n; i++)
        if (p[i] < 0x80 || p[i] > 0xBF) return 0;
    return n;
}

static int put_utf8(Buf *b, unsigned cp) {
    unsigned char s[4];
    size_t n;
    if (cp < 0x80) { s[0] = (unsigned char)cp; n = 1; }
    else if (cp < 0x800) { s[0] = (unsigned char)(0xC0 | (cp >> 6)); s[1] = (unsigned char)(0x80 | (cp & 0x3F)); n = 2; }
    else if (cp < 0x10000) {
        s[0] = (unsigned char)(0xE0 | (cp >> 12));
        s[1] = (unsigned char)(0x80 | ((cp >> 6) & 0x3F));
        s[2] = (unsigned char)(0x80 | (cp & 0x3F));
        n = 3;
    } else {
        s[0] = (unsigned char)(0xF0 | (cp >> 18));
        s[1] = (unsigned char)(0x80 | ((cp >> 12) & 0x3F));
        s[2] = (unsigned char)(0x80 | ((cp >> 6) & 0x3F));
        s[3] = (unsigned char)(0x80 | (cp & 0x3F));
        n = 4;
    }
    return buf_put(b, s, n);
}

/* A JSON string at *pp (just after its opening quote), decoded onto out. 1: done, 0: not JSON
 * (or a lone surrogate), -1: out of memory. */
static int scan_string(const char **pp, const char *end, Buf *out) {
    const char *p = *pp;
    for (;;) {
        const char *run = p;
        while (end - p >= 8) { /* 8 bytes at a time while none is '"', '\\', a control or non-ASCII byte */
            uint64_t w;
            memcpy(&w, p, 8);
            const uint64_t ones = 0x0101010101010101ull, highs = 0x8080808080808080ull;
            uint64_t quote = w ^ (ones * '"'), backslash = w ^ (ones * '\\');
            uint64_t special = ((quote - ones) & ~quote) | ((backslash - ones) & ~backslash) | (w - ones * 0x20) | w;
            if (special & highs) break;
            p += 8;
        }
        while (p < end) {
            unsigned char c = (unsigned char)*p;
            if (c == '"' || c == '\\' || c < 0x20 || c >= 0x80) break;
            p++;
        }
        if (p > run && buf_put(out, run, (size_t)(p - run))) return -1;
        if (p >= end) return 0;
        unsigned char c = (unsigned char)*p;
        if (c == '"') {
            *pp = p + 1;
            return 1;
        }
        if (c < 0x20) return 0;
        if (c >= 0x80) {
            int n = utf8_length((const unsigned char *)p, (const unsigned char *)end);
            if (!n) return 0;
            if (buf_put(out, p, (size_t)n)) return -1;
            p += n;
            continue;
        }
        /* an escape */
        if (end - p < 2) return 0;
        char e = p[1];
        char plain;
        switch (e) {
        case '"': plain = '"'; break;
        case '\\': plain = '\\'; break;
        case '/': plain = '/'; break;
        case 'b': plain = '\b'; break;
        case 'f': plain = '\f'; break;
        case 'n': plain = '\n'; break;
        case 'r': plain = '\r'; break;
        case 't': plain = '\t'; break;
        case 'u': {
            unsigned cp, low;
            if (end - p < 6 || !hex4(p + 2, &cp)) return 0;
            p += 6;
            if (cp >= 0xDC00 && cp <= 0xDFFF) return 0;
            if (cp >= 0xD800 && cp <= 0xDBFF) {
                if (end - p < 6 || p[0] != '\\' || p[1] != 'u' || !hex4(p + 2, &low)) return 0;
                if (low < 0xDC00 || low > 0xDFFF) return 0;
                cp = 0x10000 + ((cp - 0xD800) << 10) + (low - 0xDC00);
                p += 6;
            }
            if (put_utf8(out, cp)) return -1;
            continue;
        }
        default: return 0;
        }
        if (buf_put(out, &plain, 1)) return -1;
        p += 2;
    }
}

static int literal_null(const char **pp, const char *end) {
    if (end - *pp >= 4 && memcmp(*pp, "null", 4) == 0) {
        *pp += 4;
        return 1;
    }
    return 0;
}

/* a column first seen at this row: the rows before it are nulls */
static int column_start(Column *c, int key, size_t rows) {
    c->present = 1;
    if (key == K_SCORE) {
        if (buf_reserve(&c->data, rows * sizeof(double))) return -1;
        memset(c->data.data, 0, rows * sizeof(double));
        c->data.len = rows * sizeof(double);
    } else {
        if (buf_reserve(&c->offsets, (rows + 1) * sizeof(int32_t))) return -1;
        memset(c->offsets.data, 0, (rows + 1) * sizeof(int32_t));
        c->offsets.len = (rows + 1) * sizeof(int32_t);
    }
    if (rows && put_bit(&c->valid, rows - 1, 0)) return -1;
    c->nulls = rows;
    return 0;
}

/* row's value of column c is null */
static int put_null(Column *c, size_t row) {
    c->nulls++;
    return put_bit(&c->valid, row, 0);
}

static int note_slow(Reader *r, const char *base, const char *start, const char *stop, int column, size_t index) {
    Slow s = {(size_t)(start - base), (size_t)(stop - start), column, index};
    return buf_put(&r->slow, &s, sizeof s);
}

/* The value of key k at *pp. 1: read, 0: outside the shape, -1: out of memory. */
static int scan_value(Reader *r, int k, const char *base, const char **pp, const char *end) {
    Column *c = &r->col[k];
    const char *p = *pp;
    size_t row = r->rows;
    if (k == K_BOX) {
        if (literal_null(&p, end)) {
            if (put_null(c, row)) return -1;
        } else {
            if (p >= end || *p != '[') return 0;
            p++;
            for (int i = 0; i < 4; i++) {
                while (p < end && IS_WS(*p)) p++;
                const char *start = p;
                double v = 0.0;
                int got = scan_number(&p, end, &v);
                if (!got) return 0;
                size_t index = c->data.len / sizeof(double);
                if (got == 2 && note_slow(r, base, start, p, k, index)) return -1;
                if (put_f64(&c->data, v)) return -1;
                while (p < end && IS_WS(*p)) p++;
                if (p >= end || *p != (i < 3 ? ',' : ']')) return 0;
                p++;
            }
            if (put_bit(&c->valid, row, 1)) return -1;
        }
        if (put_i32(&c->offsets, (int32_t)(c->data.len / sizeof(double)))) return -1;
    } else if (k == K_SCORE) {
        double v = 0.0;
        if (literal_null(&p, end)) {
            if (put_null(c, row)) return -1;
        } else {
            const char *start = p;
            int got = scan_number(&p, end, &v);
            if (!got) return 0;
            if (got == 2 && note_slow(r, base, start, p, k, row)) return -1;
            if (put_bit(&c->valid, row, 1)) return -1;
        }
        if (put_f64(&c->data, v)) return -1;
    } else {
        if (k != K_SAMPLE_ID && literal_null(&p, end)) {
            if (put_null(c, row)) return -1;
        } else {
            if (p >= end || *p != '"') return 0;
            p++;
            int got = scan_string(&p, end, &c->data);
            if (got <= 0) return got;
            if (c->data.len > INT32_MAX) return 0;
            if (put_bit(&c->valid, row, 1)) return -1;
        }
        if (put_i32(&c->offsets, (int32_t)c->data.len)) return -1;
    }
    *pp = p;
    return 1;
}

/* a column missing from this row: a null */
static int column_null(Column *c, int k, size_t row) {
    if (put_null(c, row)) return -1;
    if (k == K_SCORE) return put_f64(&c->data, 0.0);
    int32_t last;
    memcpy(&last, c->offsets.data + c->offsets.len - sizeof last, sizeof last);
    return put_i32(&c->offsets, last);
}

static const size_t KEY_LENGTHS[N_KEYS] = {9, 3, 5, 9, 10, 9, 5, 8};

static int match_key(const char *s, size_t n) {
    for (int k = 0; k < N_KEYS; k++)
        if (KEY_LENGTHS[k] == n && memcmp(KEY_NAMES[k], s, n) == 0) return k;
    return -1;
}

/* One line [p, end). 1: a row, 0: outside the shape, -1: out of memory. */
static int scan_line(Reader *r, const char *base, const char *p, const char *end) {
    unsigned seen = 0;
    while (p < end && IS_WS(*p)) p++;
    if (p >= end || *p != '{') return 0;
    p++;
    for (;;) {
        while (p < end && IS_WS(*p)) p++;
        if (p >= end || *p != '"') return 0;
        const char *key = ++p;
        while (p < end && *p != '"' && *p != '\\' && (unsigned char)*p >= 0x20 && (unsigned char)*p < 0x80) p++;
        if (p >= end || *p != '"') return 0;
        int k = match_key(key, (size_t)(p - key));
        if (k < 0 || (seen & (1u << k))) return 0;
        seen |= 1u << k;
        p++;
        while (p < end && IS_WS(*p)) p++;
        if (p >= end || *p != ':') return 0;
        p++;
        while (p < end && IS_WS(*p)) p++;
        Column *c = &r->col[k];
        if (!c->present) {
            if (k <= K_BOX) {
                if (r->rows) return 0; /* (both are in every row) */
                c->present = 1;
                if (put_i32(&c->offsets, 0)) return -1;
            } else if (column_start(c, k, r->rows)) {
                return -1;
            }
        }
        int got = scan_value(r, k, base, &p, end);
        if (got <= 0) return got;
        while (p < end && IS_WS(*p)) p++;
        if (p < end && *p == ',') {
            p++;
            continue;
        }
        if (p < end && *p == '}') {
            p++;
            break;
        }
        return 0;
    }
    while (p < end && IS_WS(*p)) p++;
    if (p != end) return 0;
    if (!(seen & (1u << K_SAMPLE_ID)) || !(seen & (1u << K_BOX))) return 0;
    for (int k = K_SCORE; k < N_KEYS; k++)
        if (r->col[k].present && !(seen & (1u << k)) && column_null(&r->col[k], k, r->rows)) return -1;
    r->rows++;
    return 1;
}

/* Buffers sized for as many rows as the file holds lines as long as its first one (`line`
 * bytes with its newline), ids as long as the first one, so that they rarely grow. Only a hint:
 * where the memory cannot be had, the buffers grow as they fill (buf_reserve leaves them as they
 * were). */
static void reserve_rows(Reader *r, size_t size, size_t line, size_t id_bytes) {
    Column *ids = &r->col[K_SAMPLE_ID], *box = &r->col[K_BOX];
    size_t rows = size / line + 1;
    buf_reserve(&ids->offsets, (rows + 1) * sizeof(int32_t));
    buf_reserve(&ids->data, rows * id_bytes + (rows * id_bytes) / 16);
    buf_reserve(&ids->valid, rows / 8 + 1);
    buf_reserve(&box->offsets, (rows + 1) * sizeof(int32_t));
    buf_reserve(&box->data, rows * 4 * sizeof(double));
    buf_reserve(&box->valid, rows / 8 + 1);
}

/* Every line of [base, base + size). 1: all rows read, 0: outside the shape, -1: out of memory. */
static int scan_all(Reader *r, const char *base, size_t size) {
    const char *p = base, *stop = base + size;
    if (size > INT32_MAX / 2) return 0; /* int32 offsets: such files are read the general way */
    while (p < stop) {
        const char *newline = memchr(p, '\n', (size_t)(stop - p));
        const char *end = newline ? newline : stop;
        int got = scan_line(r, base, p, end);
        if (got <= 0) return got;
        if (r->rows == 1) reserve_rows(r, size, (size_t)(end - p) + 1, r->col[K_SAMPLE_ID].data.len);
        p = newline ? newline + 1 : stop;
    }
    return r->rows > 0;
}

static PyObject *block_from(Buf *b) {
    Block *block = PyObject_New(Block, &BlockType);
    if (!block) return NULL;
    char *data = b->data;
    if (data && b->len < b->cap) {
        char *smaller = realloc(data, b->len ? b->len : 1);
        if (smaller) data = smaller;
    }
    block->data = data;
    block->size = (Py_ssize_t)b->len;
    b->data = NULL;
    b->len = b->cap = 0;
    return (PyObject *)block;
}

/* The numbers scan_number left (an integer zero, "-0" included, never is one: it is exact). */
static int convert_slow(Reader *r, const char *base) {
    Slow *entries = (Slow *)r->slow.data;
    size_t n = r->slow.len / sizeof(Slow);
    char small[64];
    for (size_t i = 0; i < n; i++) {
        Slow *s = &entries[i];
        char *text = s->length < sizeof small ? small : malloc(s->length + 1);
        if (!text) {
            PyErr_NoMemory();
            return -1;
        }
        memcpy(text, base + s->offset, s->length);
        text[s->length] = 0;
        char *stop = NULL;
        double v = PyOS_string_to_double(text, &stop, NULL);
        int whole = stop == text + s->length;
        if (text != small) free(text);
        if (v == -1.0 && PyErr_Occurred()) return -1;
        if (!whole) {
            PyErr_SetString(PyExc_ValueError, "number not converted whole");
            return -1;
        }
        memcpy(r->col[s->column].data.data + s->index * sizeof(double), &v, sizeof v);
    }
    return 0;
}

PyDoc_STRVAR(parse_doc,
             "parse(data) -> dict | None\n\n"
             "The rows of a JSON Lines predictions file (any bytes-like object) as arrow buffers:\n"
             "{'rows': n, name: (validity or None, nulls, offsets, data), ...} for the columns that\n"
             "occur ('box': list offsets and float64 values; 'score': float64 values, offsets None).\n"
             "None when some line is outside the shape this reader takes (see the module source).");

static PyObject *parse(PyObject *module, PyObject *arg) {
    (void)module;
    Py_buffer view;
    if (PyObject_GetBuffer(arg, &view, PyBUF_SIMPLE) < 0) return NULL;
    Reader r;
    memset(&r, 0, sizeof r);
    int got;
    Py_BEGIN_ALLOW_THREADS
    got = scan_all(&r, (const char *)view.buf, (size_t)view.len);
    Py_END_ALLOW_THREADS
    PyObject *result = NULL;
    if (got < 0) {
        PyErr_NoMemory();
        goto done;
    }
    if (got == 0) {
        result = Py_NewRef(Py_None);
        goto done;
    }
    if (convert_slow(&r, (const char *)view.buf) < 0) goto done;
    result = PyDict_New();
    if (!result) goto done;
    PyObject *rows = PyLong_FromSize_t(r.rows);
    if (!rows || PyDict_SetItemString(result, "rows", rows) < 0) {
        Py_XDECREF(rows);
        Py_CLEAR(result);
        goto done;
    }
    Py_DECREF(rows);
    for (int k = 0; k < N_KEYS; k++) {
        Column *c = &r.col[k];
        if (!c->present) continue;
        PyObject *valid = c->nulls ? block_from(&c->valid) : Py_NewRef(Py_None);
        PyObject *offsets = k == K_SCORE ? Py_NewRef(Py_None) : block_from(&c->offsets);
        PyObject *data = block_from(&c->data);
        PyObject *entry = valid && offsets && data ? Py_BuildValue("(OnOO)", valid, (Py_ssize_t)c->nulls, offsets, data) : NULL;
        Py_XDECREF(valid);
        Py_XDECREF(offsets);
        Py_XDECREF(data);
        if (!entry || PyDict_SetItemString(result, KEY_NAMES[k], entry) < 0) {
            Py_XDECREF(entry);
            Py_CLEAR(result);
            goto done;
        }
        Py_DECREF(entry);
    }
done:
    reader_free(&r);
    PyBuffer_Release(&view);
    return result;
}

static PyMethodDef methods[] = {
    {"parse", parse, METH_O, parse_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "evaluators._jsonl",
    "A strict reader for JSON Lines predictions rows, straight into arrow buffers.", -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__jsonl(void) {
    if (PyType_Ready(&BlockType) < 0) return NULL;
    return PyModule_Create(&module_def);
}
