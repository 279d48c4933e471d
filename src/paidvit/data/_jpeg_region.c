/* Strict grey JPEG decoding of a region, at a DCT-scaled size (libjpeg-turbo >= 1.5).
 *
 * The one thing no Python binding here exposes: libjpeg-turbo's jpeg_crop_scanline and
 * jpeg_skip_scanlines, which decode only the columns and rows a crop needs (docs/data.md,
 * "Only the region the views read"). Rows above the region are entropy-decoded but not
 * inverse-transformed; rows below it are not read (they cannot change its pixels). Every
 * libjpeg warning met on the way ("Corrupt JPEG data", "Premature end of JPEG file") is
 * an error, as simplejpeg's strict=True in paidvit.data.decoding, and libjpeg's fatal
 * errors return here through setjmp/longjmp (which a ctypes binding could not do).
 *
 * decode_gray_region(data, denom, x0, y0, x1, y1) -> (pixels: bytearray, x, y, w, h)
 *   data: the JPEG file's bytes; denom: 1, 2, 4 or 8 (libjpeg's scale_denom);
 *   x0, y0, x1, y1: the wanted region in scaled pixels, half-open, inside the scaled
 *   image. The decoded region contains it: x is moved down to an iMCU column and w
 *   rounded up by libjpeg, rows are exact. pixels: h rows of w bytes.
 * Raises ValueError with libjpeg's message for anything it cannot decode cleanly.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <setjmp.h>
#include <stdio.h>
#include <string.h>

#include <jpeglib.h>

typedef struct {
    struct jpeg_error_mgr pub;
    jmp_buf escape;
    char message[JMSG_LENGTH_MAX];
} strict_error_mgr;

static void fail(j_common_ptr cinfo) {
    strict_error_mgr *err = (strict_error_mgr *)cinfo->err;
    (*cinfo->err->format_message)(cinfo, err->message);
    longjmp(err->escape, 1);
}

static void on_message(j_common_ptr cinfo, int level) {
    if (level < 0) { /* a warning: corrupt data libjpeg would otherwise patch over */
        fail(cinfo);
    }
}

static PyObject *decode_gray_region(PyObject *self, PyObject *args) {
    Py_buffer data;
    int denom, x0, y0, x1, y1;
    (void)self;
    if (!PyArg_ParseTuple(args, "y*iiiii", &data, &denom, &x0, &y0, &x1, &y1)) {
        return NULL;
    }
    if (!(denom == 1 || denom == 2 || denom == 4 || denom == 8) || x0 < 0 || y0 < 0 ||
        x1 <= x0 || y1 <= y0) {
        PyBuffer_Release(&data);
        PyErr_SetString(PyExc_ValueError, "bad scale or empty region");
        return NULL;
    }

    struct jpeg_decompress_struct cinfo;
    strict_error_mgr err;
    PyObject *volatile out = NULL;
    JDIMENSION x = (JDIMENSION)x0, w = (JDIMENSION)(x1 - x0);
    volatile int failed = 0, outside = 0;

    cinfo.err = jpeg_std_error(&err.pub);
    err.pub.error_exit = fail;
    err.pub.emit_message = on_message;
    err.message[0] = '\0';
    jpeg_create_decompress(&cinfo);

    if (setjmp(err.escape)) {
        failed = 1;
    } else {
        jpeg_mem_src(&cinfo, (const unsigned char *)data.buf, (unsigned long)data.len);
        jpeg_read_header(&cinfo, TRUE);
        cinfo.out_color_space = JCS_GRAYSCALE;
        cinfo.scale_num = 1;
        cinfo.scale_denom = (unsigned int)denom;
        jpeg_start_decompress(&cinfo);
        if ((JDIMENSION)x1 > cinfo.output_width || (JDIMENSION)y1 > cinfo.output_height) {
            outside = 1;
            jpeg_abort_decompress(&cinfo);
        } else {
            if (w < cinfo.output_width) {
                jpeg_crop_scanline(&cinfo, &x, &w);
            }
            if (y0 > 0) {
                jpeg_skip_scanlines(&cinfo, (JDIMENSION)y0);
            }
            out = PyByteArray_FromStringAndSize(NULL, (Py_ssize_t)w * (y1 - y0));
            if (out != NULL) {
                JSAMPROW row = (JSAMPROW)PyByteArray_AS_STRING(out);
                while (cinfo.output_scanline < (JDIMENSION)y1) {
                    jpeg_read_scanlines(&cinfo, &row, 1);
                    row += w;
                }
                if (cinfo.output_scanline < cinfo.output_height) {
                    jpeg_skip_scanlines(&cinfo, cinfo.output_height - cinfo.output_scanline);
                }
                jpeg_finish_decompress(&cinfo);
            } else {
                jpeg_abort_decompress(&cinfo);
            }
        }
    }
    jpeg_destroy_decompress(&cinfo);

    PyBuffer_Release(&data);
    if (failed) {
        Py_XDECREF(out);
        PyErr_SetString(PyExc_ValueError, err.message[0] ? err.message : "JPEG decode failed");
        return NULL;
    }
    if (outside) {
        PyErr_SetString(PyExc_ValueError, "region outside the scaled image");
        return NULL;
    }
    if (out == NULL) {
        return NULL; /* MemoryError */
    }
    return Py_BuildValue("(Niiii)", out, (int)x, y0, (int)w, y1 - y0);
}

static PyMethodDef methods[] = {
    {"decode_gray_region", decode_gray_region, METH_VARARGS,
     "decode_gray_region(data, denom, x0, y0, x1, y1) -> (pixels, x, y, w, h)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "_jpeg_region",
    .m_doc = "Strict grey JPEG region decoding with libjpeg-turbo's crop and skip.",
    .m_size = -1,
    .m_methods = methods,
};

PyMODINIT_FUNC PyInit__jpeg_region(void) { return PyModule_Create(&module); }
