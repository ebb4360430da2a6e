/* fmu_host: a minimal FMI 2.0 co-simulation importer for the platform tests (tests/fmu.rs).
 *
 * Loads an FMU's shared library (LoadLibrary/GetProcAddress on Windows, dlopen/dlsym
 * elsewhere), instantiates it, sets its parameters, steps it through a recorded input sequence
 * and prints every step's outputs as the hex bit patterns of the doubles, so that the runs on
 * different platforms can be compared bit for bit. Built with cc (linux64), x86_64-w64-mingw32-gcc
 * (win64, run under Wine) and aarch64-linux-gnu-gcc (aarch64, run under qemu-aarch64).
 *
 * Usage: fmu_host LIBRARY INPUT_FILE
 *
 * INPUT_FILE, whitespace-separated tokens (strings without spaces):
 *   guid GUID
 *   integers N   then N pairs: VR VALUE         (parameters, set in initialization mode)
 *   strings N    then N pairs: VR STRING
 *   reals N      then N pairs: VR HEXBITS
 *   inputs N     then N VRs                     (Real inputs, set before every step)
 *   outputs N    then N VRs                     (Real outputs, printed after every step)
 *   int_outputs N then N VRs                    (Integer outputs, printed after every step)
 *   step HEXBITS                                (communication step size h)
 *   steps K      then K rows of N HEXBITS       (the inputs of step k, which runs from k h)
 *
 * Output: one line per step, "k doStep-status hex... int...", then "done". Messages the FMU logs
 * go to stderr. Exit status 0 when every call returned fmi2OK or fmi2Warning.
 */
#include <inttypes.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
typedef HMODULE library_t;
static library_t open_library(const char *path) { return LoadLibraryA(path); }
static void *symbol(library_t lib, const char *name) { return (void *)GetProcAddress(lib, name); }
static void close_library(library_t lib) { FreeLibrary(lib); }
static void library_error(const char *path) {
    fprintf(stderr, "fmu_host: LoadLibrary(%s) failed: error %lu\n", path, (unsigned long)GetLastError());
}
#else
#include <dlfcn.h>
typedef void *library_t;
static library_t open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *symbol(library_t lib, const char *name) { return dlsym(lib, name); }
static void close_library(library_t lib) { dlclose(lib); }
static void library_error(const char *path) {
    fprintf(stderr, "fmu_host: dlopen(%s) failed: %s\n", path, dlerror());
}
#endif

/* The FMI 2.0 types this host needs (fmi2TypesPlatform.h, fmi2FunctionTypes.h). */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef int fmi2Status; /* fmi2OK 0, fmi2Warning 1, fmi2Discard 2, fmi2Error 3, fmi2Fatal 4 */
enum { fmi2ModelExchange = 0, fmi2CoSimulation = 1 };

typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*fmi2InstantiateTYPE)(fmi2String, int, fmi2String, fmi2String,
                                             const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*fmi2SetupExperimentTYPE)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,
                                              fmi2Real);
typedef fmi2Status (*fmi2ComponentTYPE)(fmi2Component);
typedef void (*fmi2FreeInstanceTYPE)(fmi2Component);
typedef fmi2Status (*fmi2RealTYPE)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*fmi2SetRealTYPE)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *);
typedef fmi2Status (*fmi2IntegerTYPE)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Integer *);
typedef fmi2Status (*fmi2SetIntegerTYPE)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Integer *);
typedef fmi2Status (*fmi2SetStringTYPE)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2String *);
typedef fmi2Status (*fmi2DoStepTYPE)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef const char *(*fmi2GetStringTYPE)(void);

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s status %d %s] ", name ? name : "?", status, category ? category : "?");
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static FILE *input;

static void fail(const char *what) {
    fprintf(stderr, "fmu_host: %s\n", what);
    exit(2);
}

static const char *token(void) {
    static char buf[4096];
    if (fscanf(input, "%4095s", buf) != 1) fail("the input file ends early");
    return buf;
}

static void keyword(const char *want) {
    if (strcmp(token(), want) != 0) {
        fprintf(stderr, "fmu_host: expected '%s' in the input file\n", want);
        exit(2);
    }
}

static unsigned long count(const char *want) {
    keyword(want);
    return strtoul(token(), NULL, 10);
}

static double real_bits(const char *hex) {
    uint64_t bits = (uint64_t)strtoull(hex, NULL, 16);
    double x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

static void *need(library_t lib, const char *name) {
    void *f = symbol(lib, name);
    if (!f) {
        fprintf(stderr, "fmu_host: the library does not export %s\n", name);
        exit(2);
    }
    return f;
}

static void check(const char *call, fmi2Status s) {
    if (s > 1) {
        fprintf(stderr, "fmu_host: %s returned status %d\n", call, s);
        exit(1);
    }
}

static fmi2ValueReference *vrs(unsigned long n) {
    fmi2ValueReference *v = calloc(n ? n : 1, sizeof *v);
    unsigned long i;
    if (!v) fail("out of memory");
    for (i = 0; i < n; i++) v[i] = (fmi2ValueReference)strtoul(token(), NULL, 10);
    return v;
}

int main(int argc, char **argv) {
    library_t lib;
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    char guid[256];
    unsigned long i, j, n, n_in, n_out, n_int, steps;
    fmi2ValueReference *in_vr, *out_vr, *int_vr;
    double h, *u, *y;
    int *yi;

    if (argc != 3) fail("usage: fmu_host LIBRARY INPUT_FILE");
    input = fopen(argv[2], "r");
    if (!input) fail("cannot open the input file");
    lib = open_library(argv[1]);
    if (!lib) {
        library_error(argv[1]);
        return 3;
    }
    fmi2InstantiateTYPE instantiate = (fmi2InstantiateTYPE)need(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE setup = (fmi2SetupExperimentTYPE)need(lib, "fmi2SetupExperiment");
    fmi2ComponentTYPE enter = (fmi2ComponentTYPE)need(lib, "fmi2EnterInitializationMode");
    fmi2ComponentTYPE exit_init = (fmi2ComponentTYPE)need(lib, "fmi2ExitInitializationMode");
    fmi2ComponentTYPE terminate = (fmi2ComponentTYPE)need(lib, "fmi2Terminate");
    fmi2FreeInstanceTYPE free_instance = (fmi2FreeInstanceTYPE)need(lib, "fmi2FreeInstance");
    fmi2SetRealTYPE set_real = (fmi2SetRealTYPE)need(lib, "fmi2SetReal");
    fmi2RealTYPE get_real = (fmi2RealTYPE)need(lib, "fmi2GetReal");
    fmi2SetIntegerTYPE set_integer = (fmi2SetIntegerTYPE)need(lib, "fmi2SetInteger");
    fmi2IntegerTYPE get_integer = (fmi2IntegerTYPE)need(lib, "fmi2GetInteger");
    fmi2SetStringTYPE set_string = (fmi2SetStringTYPE)need(lib, "fmi2SetString");
    fmi2DoStepTYPE do_step = (fmi2DoStepTYPE)need(lib, "fmi2DoStep");
    fmi2GetStringTYPE get_version = (fmi2GetStringTYPE)need(lib, "fmi2GetVersion");
    fmi2GetStringTYPE get_types_platform = (fmi2GetStringTYPE)need(lib, "fmi2GetTypesPlatform");
    fprintf(stderr, "fmu_host: FMI %s, types platform %s\n", get_version(), get_types_platform());

    keyword("guid");
    strncpy(guid, token(), sizeof guid - 1);
    guid[sizeof guid - 1] = 0;
    c = instantiate("fmu_host", fmi2CoSimulation, guid, "", &callbacks, 0, 0);
    if (!c) fail("fmi2Instantiate returned NULL");
    check("fmi2SetupExperiment", setup(c, 0, 0.0, 0.0, 0, 0.0));
    check("fmi2EnterInitializationMode", enter(c));
    n = count("integers");
    for (i = 0; i < n; i++) {
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(token(), NULL, 10);
        fmi2Integer x = (fmi2Integer)strtol(token(), NULL, 10);
        check("fmi2SetInteger", set_integer(c, &vr, 1, &x));
    }
    n = count("strings");
    for (i = 0; i < n; i++) {
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(token(), NULL, 10);
        fmi2String s = token();
        check("fmi2SetString", set_string(c, &vr, 1, &s));
    }
    n = count("reals");
    for (i = 0; i < n; i++) {
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(token(), NULL, 10);
        fmi2Real x = real_bits(token());
        check("fmi2SetReal", set_real(c, &vr, 1, &x));
    }
    check("fmi2ExitInitializationMode", exit_init(c));

    n_in = count("inputs");
    in_vr = vrs(n_in);
    n_out = count("outputs");
    out_vr = vrs(n_out);
    n_int = count("int_outputs");
    int_vr = vrs(n_int);
    keyword("step");
    h = real_bits(token());
    steps = count("steps");
    u = calloc(n_in + 1, sizeof *u);
    y = calloc(n_out + 1, sizeof *y);
    yi = calloc(n_int + 1, sizeof *yi);
    if (!u || !y || !yi) fail("out of memory");
    for (i = 0; i < steps; i++) {
        fmi2Status s;
        for (j = 0; j < n_in; j++) u[j] = real_bits(token());
        if (n_in) check("fmi2SetReal", set_real(c, in_vr, n_in, u));
        s = do_step(c, (double)i * h, h, 1);
        check("fmi2DoStep", s);
        if (n_out) check("fmi2GetReal", get_real(c, out_vr, n_out, y));
        if (n_int) check("fmi2GetInteger", get_integer(c, int_vr, n_int, yi));
        printf("%lu %d", i, s);
        for (j = 0; j < n_out; j++) {
            uint64_t bits;
            memcpy(&bits, &y[j], sizeof bits);
            printf(" %016" PRIx64, bits);
        }
        for (j = 0; j < n_int; j++) printf(" %d", yi[j]);
        printf("\n");
    }
    check("fmi2Terminate", terminate(c));
    free_instance(c);
    close_library(lib);
    printf("done\n");
    fclose(input);
    return 0;
}
