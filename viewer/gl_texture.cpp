#include "viewer/gl_texture.h"

#include "core/error.h"

namespace photorig::viewer {

GLuint UploadTexture(const TextureSpec& spec, GLuint existing) {
  PHOTORIG_CHECK_GE(spec.width, 1);
  PHOTORIG_CHECK_GE(spec.height, 1);
  GLuint texture = existing;
  if (!texture) glGenTextures(1, &texture);
  glBindTexture(GL_TEXTURE_2D, texture);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAX_LEVEL, 0);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, spec.filter);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, spec.filter);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, spec.wrap_s);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, spec.wrap_t);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTexImage2D(GL_TEXTURE_2D, 0, spec.internal_format, spec.width, spec.height, 0, spec.format, spec.type, spec.data);
  return texture;
}

void SetTextureSampling(GLuint texture, GLint filter, GLint wrap_s, GLint wrap_t) {
  glBindTexture(GL_TEXTURE_2D, texture);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, filter);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, filter);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, wrap_s);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, wrap_t);
}

}  // namespace photorig::viewer
