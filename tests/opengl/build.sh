#!/usr/bin/env bash
# Builds the OpenGL reference renderer: build.sh OUTPUT_BINARY. Needs gcc and the EGL and
# OpenGL development files (.ci/install-gl installs them). GL_REFERENCE_CC overrides gcc.
set -euo pipefail
out=${1:?usage: build.sh OUTPUT_BINARY}
here=$(cd "$(dirname "$0")" && pwd)
${GL_REFERENCE_CC:-gcc} -std=c99 -O2 -Wall -Wextra -Werror -o "$out" "$here/gl_stencil.c" -lEGL -lOpenGL
