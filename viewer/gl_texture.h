#pragma once
// Internal to viewer/ (includes the GL header): the one place that creates a 2D texture and
// sets its sampling parameters, for the material maps, the photo, the overlay font and the
// renderer's intermediate targets.

#include <epoxy/gl.h>

namespace photorig::viewer {

struct TextureSpec {
  int width = 0, height = 0;         // >= 1
  GLint internal_format = GL_RGBA8;  // e.g. GL_RGBA16F, GL_RGBA32UI, GL_SRGB8_ALPHA8
  GLenum format = GL_RGBA;           // of `data`: GL_RGBA, GL_RGBA_INTEGER, GL_RED, ...
  GLenum type = GL_UNSIGNED_BYTE;    // of `data`
  const void* data = nullptr;        // rows bottom-up as GL reads them, tightly packed; may be null
  GLint filter = GL_NEAREST;         // min and mag (no mipmaps: GL_TEXTURE_MAX_LEVEL 0)
  GLint wrap_s = GL_CLAMP_TO_EDGE;
  GLint wrap_t = GL_CLAMP_TO_EDGE;
};

// Creates a texture (or re-specifies `existing`), uploads `data` and leaves it bound to
// GL_TEXTURE_2D of the active unit. Returns its name.
GLuint UploadTexture(const TextureSpec& spec, GLuint existing = 0);

// Filter (min and mag) and wrap modes of an existing texture.
void SetTextureSampling(GLuint texture, GLint filter, GLint wrap_s, GLint wrap_t = GL_CLAMP_TO_EDGE);

}  // namespace photorig::viewer
