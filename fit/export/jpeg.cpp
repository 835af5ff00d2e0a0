#include "fit/export/jpeg.h"

// clang-format off
#include <cstdio>
#include <csetjmp>
#include <jpeglib.h>
// clang-format on

#include <cstdlib>
#include <cstring>

#include "core/error.h"

namespace photorig::fit::exporter {
namespace {

struct ErrorManager {
  jpeg_error_mgr pub;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX] = {0};
};

void OnError(j_common_ptr cinfo) {
  auto* err = reinterpret_cast<ErrorManager*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, err->message);
  std::longjmp(err->jump, 1);
}

// A corrupt stream's warnings (e.g. "premature end of data") are errors here: a truncated
// plane must not decode as grey.
void OnWarning(j_common_ptr cinfo, int level) {
  if (level < 0) OnError(cinfo);
}

}  // namespace

std::vector<uint8_t> EncodeJpeg(const uint8_t* rgb, int width, int height, int quality) {
  PHOTORIG_CHECK_GT(width, 0);
  PHOTORIG_CHECK_GT(height, 0);
  jpeg_compress_struct cinfo;
  ErrorManager err;
  cinfo.err = jpeg_std_error(&err.pub);
  err.pub.error_exit = OnError;
  unsigned char* buffer = nullptr;
  unsigned long size = 0;  // NOLINT(runtime/int): libjpeg's type
  if (setjmp(err.jump)) {
    jpeg_destroy_compress(&cinfo);
    std::free(buffer);
    PHOTORIG_CHECK(false && "libjpeg failed to encode a plane");
  }
  jpeg_create_compress(&cinfo);
  jpeg_mem_dest(&cinfo, &buffer, &size);
  cinfo.image_width = static_cast<JDIMENSION>(width);
  cinfo.image_height = static_cast<JDIMENSION>(height);
  cinfo.input_components = 3;
  cinfo.in_color_space = JCS_RGB;
  jpeg_set_defaults(&cinfo);
  jpeg_set_quality(&cinfo, quality, TRUE);
  // Stored as RGB (an Adobe marker with transform 0), not YCbCr: the three channels are
  // independent coefficients, and the colour transform's rounding and its spreading of one
  // channel's DCT error into the others cost more than the lost luma/chroma split saves.
  jpeg_set_colorspace(&cinfo, JCS_RGB);
  for (int c = 0; c < 3; ++c) cinfo.comp_info[c].h_samp_factor = cinfo.comp_info[c].v_samp_factor = 1;
  cinfo.optimize_coding = TRUE;
  jpeg_start_compress(&cinfo, TRUE);
  while (cinfo.next_scanline < cinfo.image_height) {
    JSAMPROW row = const_cast<JSAMPROW>(rgb + std::size_t(cinfo.next_scanline) * width * 3);
    jpeg_write_scanlines(&cinfo, &row, 1);
  }
  jpeg_finish_compress(&cinfo);
  std::vector<uint8_t> out(buffer, buffer + size);
  jpeg_destroy_compress(&cinfo);
  std::free(buffer);
  return out;
}

std::vector<uint8_t> DecodeJpeg(const std::vector<uint8_t>& bytes, const std::filesystem::path& source,
                                int expected_width, int expected_height, int* width, int* height) {
  if (bytes.size() < 4 || bytes[0] != 0xFF || bytes[1] != 0xD8)
    core::ThrowInput(source, 0, "not a JPEG file (expected an 8-bit RGB plane)");
  jpeg_decompress_struct cinfo;
  ErrorManager err;
  cinfo.err = jpeg_std_error(&err.pub);
  err.pub.error_exit = OnError;
  err.pub.emit_message = OnWarning;
  std::vector<uint8_t> out;
  if (setjmp(err.jump)) {
    jpeg_destroy_decompress(&cinfo);
    core::ThrowInput(source, 0, std::string("truncated or corrupt JPEG plane: ") + err.message);
  }
  jpeg_create_decompress(&cinfo);
  jpeg_mem_src(&cinfo, bytes.data(), static_cast<unsigned long>(bytes.size()));  // NOLINT(runtime/int)
  jpeg_read_header(&cinfo, TRUE);
  cinfo.out_color_space = JCS_RGB;
  jpeg_start_decompress(&cinfo);
  const int w = static_cast<int>(cinfo.output_width), h = static_cast<int>(cinfo.output_height);
  if ((expected_width > 0 && w != expected_width) || (expected_height > 0 && h != expected_height)) {
    jpeg_destroy_decompress(&cinfo);
    core::ThrowInput(source, 0,
                     "plane is " + std::to_string(w) + "x" + std::to_string(h) + ", info.json says " +
                         std::to_string(expected_width) + "x" + std::to_string(expected_height));
  }
  out.resize(std::size_t(w) * h * 3);
  while (cinfo.output_scanline < cinfo.output_height) {
    JSAMPROW row = out.data() + std::size_t(cinfo.output_scanline) * w * 3;
    jpeg_read_scanlines(&cinfo, &row, 1);
  }
  jpeg_finish_decompress(&cinfo);
  jpeg_destroy_decompress(&cinfo);
  if (width) *width = w;
  if (height) *height = h;
  return out;
}

}  // namespace photorig::fit::exporter
