/* What the Python builds' backend (python_backend.c) takes from python_host.c: pythonfmu's or
 * pythonfmu3's original library, loaded beside the wrapper with the Python C API it needs, and
 * the resources folder it will read. Build-time values come in as -D string macros
 * (build/wrapper.py); the defaults below keep a plain compile working. */
#ifndef PYTHON_HOST_H
#define PYTHON_HOST_H

#ifndef NATIVE_GUID            /* the modelDescription.xml's guid / instantiationToken */
#define NATIVE_GUID ""
#endif
#ifndef NATIVE_PY_VERSION       /* "3.11" */
#define NATIVE_PY_VERSION ""
#endif
#ifndef NATIVE_LIBPYTHON_SONAME /* "libpython3.11.so.1.0" */
#define NATIVE_LIBPYTHON_SONAME ""
#endif
#ifndef NATIVE_LIBPYTHON_PATH   /* absolute path on the building machine */
#define NATIVE_LIBPYTHON_PATH ""
#endif
#ifndef NATIVE_PYTHONHOME       /* "prefix" or "prefix:exec_prefix" */
#define NATIVE_PYTHONHOME ""
#endif
#ifndef NATIVE_STDLIB_LANDMARK  /* <stdlib>/os.py */
#define NATIVE_STDLIB_LANDMARK ""
#endif
#ifndef NATIVE_PYTHONPATH       /* ':'-separated site-packages of the building environment */
#define NATIVE_PYTHONPATH ""
#endif
#ifndef NATIVE_ORIGINAL         /* "<id>_pythonfmu.so" / "<id>_pythonfmu3.so", in this library's folder */
#define NATIVE_ORIGINAL ""
#endif
#ifndef NATIVE_ORIGINAL_KIND    /* "pythonfmu" / "pythonfmu3": for messages */
#define NATIVE_ORIGINAL_KIND "pythonfmu"
#endif

/* a function of the original library, or NULL (none loaded, or it lacks one) */
INTERNAL void *original_symbol(const char *name);
/* the resources folder fmuResourceLocation names, checked to be what pythonfmu will read: a
 * malloc'ed path, or NULL with the reason in `why` (malloc'ed) */
INTERNAL char *resources_folder(const char *location, char **why);

#endif
