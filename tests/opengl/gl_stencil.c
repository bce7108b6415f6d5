/*
 * Reference renderer for tests/gl_reference.rs: draws a scene file with real OpenGL (Mesa
 * llvmpipe through EGL surfaceless, no window, no GPU) and writes the final stencil and depth
 * buffers, so the crate's CPU rasterizer can be compared with it.
 *
 * Usage: gl_stencil SCENE OUT
 *
 * SCENE (all little-endian u32 / f32):
 *   magic "SVGL", version 1, scene count, then per scene:
 *   width, height, clip_control (0 = ZERO_TO_ONE, 1 = NEGATIVE_ONE_TO_ONE), depth_clamp,
 *   clear_depth (f32), clear_stencil, draw count
 *   per draw: depth_test, depth_func (GL enum), depth_write, stencil_test,
 *             front sfail, dpfail, dppass, back sfail, dpfail, dppass (GL enums),
 *             triangle count, then 3 clip-space vertices (4 f32 each) per triangle
 * OUT, per scene: width*height stencil bytes, then width*height f32 depths; row 0 is the TOP
 * row. Scenes are batched so one process (one llvmpipe start-up) serves a whole test.
 *
 * The vertex shader passes clip-space positions through, so no GL matrix math intervenes.
 * Exit codes: 0 ok, 1 bad input or I/O, 2 no usable GL (stderr says why).
 */
#define _POSIX_C_SOURCE 199309L
#define GL_GLEXT_PROTOTYPES 1
#define EGL_EGLEXT_PROTOTYPES 1
#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <GL/glcorearb.h>
#include <stdint.h>
#include <stdio.h>
#include <time.h>
#include <stdlib.h>
#include <string.h>

static FILE *in;

static void die(int code, const char *what) {
    fprintf(stderr, "gl_stencil: %s\n", what);
    exit(code);
}

static uint32_t rd_u32(void) {
    unsigned char b[4];
    if (fread(b, 1, 4, in) != 4) die(1, "scene file truncated");
    return (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 | (uint32_t)b[3] << 24;
}

static float rd_f32(void) {
    uint32_t u = rd_u32();
    float f;
    memcpy(&f, &u, 4);
    return f;
}

static void check_gl(const char *where) {
    GLenum e = glGetError();
    if (e != GL_NO_ERROR) {
        fprintf(stderr, "gl_stencil: GL error 0x%x at %s\n", e, where);
        exit(2);
    }
}

static GLuint compile(GLenum type, const char *src) {
    GLuint s = glCreateShader(type);
    glShaderSource(s, 1, &src, NULL);
    glCompileShader(s);
    GLint ok = 0;
    glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
    if (!ok) {
        char log[1024];
        glGetShaderInfoLog(s, sizeof log, NULL, log);
        fprintf(stderr, "gl_stencil: shader: %s\n", log);
        exit(2);
    }
    return s;
}

static void context(void) {
    EGLDisplay dpy = eglGetPlatformDisplay(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, NULL);
    if (dpy == EGL_NO_DISPLAY) die(2, "no EGL surfaceless display");
    EGLint major, minor;
    if (!eglInitialize(dpy, &major, &minor)) die(2, "eglInitialize failed");
    if (!eglBindAPI(EGL_OPENGL_API)) die(2, "eglBindAPI(EGL_OPENGL_API) failed");
    const EGLint attrs[] = {EGL_CONTEXT_MAJOR_VERSION, 4, EGL_CONTEXT_MINOR_VERSION, 5,
                            EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL_NONE};
    /* EGL_KHR_no_config_context + EGL_KHR_surfaceless_context: no config, no surface. */
    EGLContext ctx = eglCreateContext(dpy, EGL_NO_CONFIG_KHR, EGL_NO_CONTEXT, attrs);
    if (ctx == EGL_NO_CONTEXT) die(2, "no OpenGL 4.5 core context (glClipControl needs 4.5)");
    if (!eglMakeCurrent(dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, ctx)) die(2, "eglMakeCurrent failed");
    const char *renderer = (const char *)glGetString(GL_RENDERER);
    fprintf(stderr, "gl_stencil: %s | %s\n", renderer, (const char *)glGetString(GL_VERSION));
    /* The comparison is against llvmpipe's rules; another driver is not what was asked for. */
    if (!renderer || !strstr(renderer, "llvmpipe")) die(2, "renderer is not llvmpipe");
}

static GLuint program(void) {
    const char *vs = "#version 450 core\nlayout(location = 0) in vec4 clip;\nvoid main() { gl_Position = clip; }\n";
    const char *fs = "#version 450 core\nvoid main() {}\n";
    GLuint prog = glCreateProgram();
    glAttachShader(prog, compile(GL_VERTEX_SHADER, vs));
    glAttachShader(prog, compile(GL_FRAGMENT_SHADER, fs));
    glLinkProgram(prog);
    GLint linked = 0;
    glGetProgramiv(prog, GL_LINK_STATUS, &linked);
    if (!linked) die(2, "program link failed");
    return prog;
}

static void scene(FILE *out) {
    uint32_t w = rd_u32(), h = rd_u32(), clip = rd_u32(), clamp = rd_u32();
    float clear_depth = rd_f32();
    uint32_t clear_stencil = rd_u32(), draws = rd_u32();
    if (w == 0 || h == 0 || w > 4096 || h > 4096) die(1, "bad size");

    GLuint fbo, rb;
    glGenFramebuffers(1, &fbo);
    glBindFramebuffer(GL_FRAMEBUFFER, fbo);
    glGenRenderbuffers(1, &rb);
    glBindRenderbuffer(GL_RENDERBUFFER, rb);
    /* 32-bit float depth, as the CPU rasterizer stores. No colour attachment: draw buffer NONE. */
    glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH32F_STENCIL8, (GLsizei)w, (GLsizei)h);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_STENCIL_ATTACHMENT, GL_RENDERBUFFER, rb);
    glDrawBuffer(GL_NONE);
    glReadBuffer(GL_NONE);
    if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) die(2, "framebuffer incomplete");
    check_gl("framebuffer");

    glViewport(0, 0, (GLsizei)w, (GLsizei)h);
    glDepthRange(0.0, 1.0);
    glClipControl(GL_LOWER_LEFT, clip ? GL_NEGATIVE_ONE_TO_ONE : GL_ZERO_TO_ONE);
    if (clamp) glEnable(GL_DEPTH_CLAMP); else glDisable(GL_DEPTH_CLAMP);
    glDisable(GL_CULL_FACE);
    glDisable(GL_SCISSOR_TEST);
    glFrontFace(GL_CCW);
    glDisable(GL_MULTISAMPLE);
    glColorMask(GL_FALSE, GL_FALSE, GL_FALSE, GL_FALSE);
    glDepthMask(GL_TRUE);
    glStencilMask(0xFF);
    glClearDepth(clear_depth);
    glClearStencil((GLint)clear_stencil);
    glClear(GL_DEPTH_BUFFER_BIT | GL_STENCIL_BUFFER_BIT);
    check_gl("setup");

    uint32_t last_n = 0;
    for (uint32_t d = 0; d < draws; d++) {
        uint32_t depth_test = rd_u32(), depth_func = rd_u32(), depth_write = rd_u32(), stencil_test = rd_u32();
        uint32_t ops[6];
        for (int k = 0; k < 6; k++) ops[k] = rd_u32();
        uint32_t n = rd_u32();
        if (n > (1u << 24)) die(1, "too many triangles");
        size_t floats = (size_t)n * 12;
        float *data = malloc(floats * sizeof(float) + 1);
        if (!data) die(1, "out of memory");
        for (size_t i = 0; i < floats; i++) data[i] = rd_f32();

        if (depth_test) glEnable(GL_DEPTH_TEST); else glDisable(GL_DEPTH_TEST);
        glDepthFunc(depth_func);
        glDepthMask(depth_write ? GL_TRUE : GL_FALSE);
        if (stencil_test) glEnable(GL_STENCIL_TEST); else glDisable(GL_STENCIL_TEST);
        glStencilFuncSeparate(GL_FRONT_AND_BACK, GL_ALWAYS, 0, 0xFF);
        glStencilOpSeparate(GL_FRONT, ops[0], ops[1], ops[2]);
        glStencilOpSeparate(GL_BACK, ops[3], ops[4], ops[5]);
        glBufferData(GL_ARRAY_BUFFER, (GLsizeiptr)(floats * sizeof(float)), data, GL_STATIC_DRAW);
        glDrawArrays(GL_TRIANGLES, 0, (GLsizei)(n * 3));
        check_gl("draw");
        free(data);
        last_n = n;
    }

    size_t px = (size_t)w * h;
    unsigned char *stencil = malloc(px);
    float *depth = malloc(px * sizeof(float));
    if (!stencil || !depth) die(1, "out of memory");
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadPixels(0, 0, (GLsizei)w, (GLsizei)h, GL_STENCIL_INDEX, GL_UNSIGNED_BYTE, stencil);
    glReadPixels(0, 0, (GLsizei)w, (GLsizei)h, GL_DEPTH_COMPONENT, GL_FLOAT, depth);
    check_gl("read");
    /* GL row 0 is the bottom; the crate's row 0 is the top. */
    for (uint32_t r = 0; r < h; r++)
        if (fwrite(stencil + (size_t)(h - 1 - r) * w, 1, w, out) != w) die(1, "write failed");
    for (uint32_t r = 0; r < h; r++)
        if (fwrite(depth + (size_t)(h - 1 - r) * w, sizeof(float), w, out) != w) die(1, "write failed");
    free(stencil);
    free(depth);
    /* Timing mode (after the results are written, so they are unaffected): the last draw again,
       GL_STENCIL_TIME_REPEATS times, each between glFinish calls; the median goes to stdout. */
    const char *repeats_text = getenv("GL_STENCIL_TIME_REPEATS");
    int repeats = repeats_text ? atoi(repeats_text) : 0;
    if (repeats > 0 && draws > 0) {
        if (repeats > 1000) repeats = 1000;
        double samples[1000];
        for (int r = 0; r < repeats; r++) {
            glFinish();
            struct timespec t0, t1;
            clock_gettime(CLOCK_MONOTONIC, &t0);
            glDrawArrays(GL_TRIANGLES, 0, (GLsizei)(last_n * 3));
            glFinish();
            clock_gettime(CLOCK_MONOTONIC, &t1);
            samples[r] = (double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec);
        }
        for (int i = 1; i < repeats; i++)
            for (int j = i; j > 0 && samples[j - 1] > samples[j]; j--) {
                double t = samples[j]; samples[j] = samples[j - 1]; samples[j - 1] = t;
            }
        printf("time_ns %.0f\n", samples[repeats / 2]);
        fflush(stdout);
    }
    glDeleteRenderbuffers(1, &rb);
    glDeleteFramebuffers(1, &fbo);
}

int main(int argc, char **argv) {
    if (argc != 3) die(1, "usage: gl_stencil SCENE OUT");
    in = fopen(argv[1], "rb");
    if (!in) die(1, "cannot open scene file");
    char magic[4];
    if (fread(magic, 1, 4, in) != 4 || memcmp(magic, "SVGL", 4) != 0) die(1, "not a scene file");
    if (rd_u32() != 1) die(1, "unknown scene version");
    uint32_t scenes = rd_u32();

    context();
    glUseProgram(program());
    GLuint vao, vbo;
    glGenVertexArrays(1, &vao);
    glBindVertexArray(vao);
    glGenBuffers(1, &vbo);
    glBindBuffer(GL_ARRAY_BUFFER, vbo);
    glEnableVertexAttribArray(0);
    glVertexAttribPointer(0, 4, GL_FLOAT, GL_FALSE, 16, (void *)0);

    FILE *out = fopen(argv[2], "wb");
    if (!out) die(1, "cannot create output file");
    for (uint32_t s = 0; s < scenes; s++) scene(out);
    fclose(in);
    if (fclose(out) != 0) die(1, "write failed");
    return 0;
}
