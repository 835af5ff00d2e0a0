#include "core/image_io.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "core/oiio_module.h"
#include "tests/testing/testing.h"

namespace photorig::core {
namespace {

Image Ramp(int w, int h, int c) {
  Image im(w, h, c);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int k = 0; k < c; ++k) im.at(x, y, k) = float((x + 3 * y + 7 * k) % 256) / 255.0f;
  return im;
}

TEST(Srgb, KnownPoints) {
  EXPECT_FLOAT_EQ(SrgbToLinear(0.0f), 0.0f);
  EXPECT_NEAR(SrgbToLinear(1.0f), 1.0f, 1e-6);
  EXPECT_NEAR(SrgbToLinear(0.5f), 0.21404f, 1e-4);        // IEC 61966-2-1
  EXPECT_NEAR(SrgbToLinear(0.04045f), 0.0031308f, 1e-6);  // the segment break
  EXPECT_NEAR(LinearToSrgb(0.18f), 0.46135f, 1e-4);       // middle grey
  for (float v = 0; v <= 1.0f; v += 0.01f) EXPECT_NEAR(LinearToSrgb(SrgbToLinear(v)), v, 1e-5) << v;
  const uint16_t* table = SrgbToLinearU16Table();
  EXPECT_EQ(table[0], 0);
  EXPECT_EQ(table[255], 65535);
  EXPECT_EQ(table[128], static_cast<uint16_t>(std::lround(SrgbToLinear(128 / 255.0f) * 65535)));
}

TEST(ImageIo, Png16RoundTripIsExact) {
  testing::TempDir dir;
  Image im(17, 9, 3);
  for (std::size_t i = 0; i < im.size(); ++i) im.data()[i] = float((i * 2654435761u) % 65536) / 65535.0f;
  WriteImage(dir / "a.png", im.view(), {.bits = 16});
  ImageInfo info;
  const Image back = ReadImage(dir / "a.png", {}, &info);
  EXPECT_EQ(info.bits_per_sample, 16);
  EXPECT_EQ(info.transfer, Transfer::kLinear);
  ASSERT_EQ(back.width(), 17);
  for (std::size_t i = 0; i < im.size(); ++i) ASSERT_NEAR(back.data()[i], im.data()[i], 0.5 / 65535) << i;
}

TEST(ImageIo, Png8RoundTripDecodesSrgb) {
  testing::TempDir dir;
  const Image im = Ramp(32, 8, 3);                    // linear values
  WriteImage(dir / "a.png", im.view(), {.bits = 8});  // encoded sRGB
  ImageInfo info;
  const Image back = ReadImage(dir / "a.png", {}, &info);
  EXPECT_EQ(info.bits_per_sample, 8);
  EXPECT_EQ(info.transfer, Transfer::kSrgb);
  // Quantisation in sRGB space: error below half a code, mapped through the transfer slope.
  for (std::size_t i = 0; i < im.size(); ++i) {
    const float v = im.data()[i];
    const float lo = SrgbToLinear(std::max(0.0f, LinearToSrgb(v) - 0.5f / 255));
    const float hi = SrgbToLinear(std::min(1.0f, LinearToSrgb(v) + 0.5f / 255));
    ASSERT_GE(back.data()[i], lo - 1e-6) << i;
    ASSERT_LE(back.data()[i], hi + 1e-6) << i;
  }
  // Forced linear decoding gives the raw codes.
  ReadOptions raw;
  raw.decode = ReadOptions::Decode::kLinear;
  const Image codes = ReadImage(dir / "a.png", raw);
  EXPECT_NEAR(codes.at(5, 0, 0), std::round(LinearToSrgb(im.at(5, 0, 0)) * 255) / 255, 1e-6);
}

TEST(ImageIo, ExrFloatRoundTripKeepsHdr) {
  testing::TempDir dir;
  Image im(5, 4, 3);
  for (std::size_t i = 0; i < im.size(); ++i) im.data()[i] = 0.001f * i * i - 0.25f;  // negative and > 1
  WriteImage(dir / "a.exr", im.view(), {.bits = 32});
  ImageInfo info;
  const Image back = ReadImage(dir / "a.exr", {}, &info);
  EXPECT_TRUE(info.is_float);
  for (std::size_t i = 0; i < im.size(); ++i) EXPECT_FLOAT_EQ(back.data()[i], im.data()[i]);
}

TEST(ImageIo, TiffAndJpegAndMetadata) {
  testing::TempDir dir;
  const Image im = Ramp(16, 16, 3);
  WriteImage(dir / "a.tif", im.view(), {.bits = 16, .metadata = {{"ImageDescription", "hello tiff"}}});
  ImageInfo info;
  const Image t = ReadImage(dir / "a.tif", {}, &info);
  EXPECT_EQ(info.metadata["ImageDescription"], "hello tiff");
  EXPECT_NEAR(t.at(3, 4, 1), im.at(3, 4, 1), 1e-4);
  WriteImage(dir / "m.exr", im.view(), {.bits = 16, .metadata = {{"photorig:note", "hello exr"}}});
  EXPECT_EQ(ReadImageInfo(dir / "m.exr").metadata["photorig:note"], "hello exr");
  WriteImage(dir / "a.jpg", im.view(), {.bits = 8});
  EXPECT_EQ(ReadImageInfo(dir / "a.jpg").format, "jpeg");
  EXPECT_EQ(ReadImageInfo(dir / "a.jpg").transfer, Transfer::kSrgb);
}

TEST(ImageIo, ReadIntoU16AndChannelMapping) {
  testing::TempDir dir;
  Image grey(6, 3, 1);
  for (std::size_t i = 0; i < grey.size(); ++i) grey.data()[i] = i / 20.0f;
  WriteImage(dir / "g.png", grey.view(), {.bits = 16});
  std::vector<uint16_t> buf(6 * 3 * 3);
  ReadOptions rgb;
  rgb.channels = 3;
  ReadImageInto(dir / "g.png", rgb, ImageView<uint16_t>(buf.data(), 6, 3, 3));
  for (int i = 0; i < 18; ++i) {
    const uint16_t expect = static_cast<uint16_t>(std::lround(i / 20.0 * 65535));
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(buf[i * 3 + c], expect, 1) << i;
  }
  std::vector<uint16_t> wrong(10 * 3 * 3);
  EXPECT_THROW(ReadImageInto(dir / "g.png", rgb, ImageView<uint16_t>(wrong.data(), 10, 3, 3)), InputError);
}

TEST(ImageIo, BadFilesNameThemselves) {
  testing::TempDir dir;
  try {
    ReadImage(dir / "missing.png");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("missing.png"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("not found"), std::string::npos);
  }
  testing::WriteText(dir / "fake.png", "this is not a png");
  EXPECT_THROW(ReadImage(dir / "fake.png"), InputError);
  // A truncated PNG: a valid one cut in half.
  const Image im = Ramp(64, 64, 3);
  WriteImage(dir / "t.png", im.view(), {.bits = 16});
  std::filesystem::resize_file(dir / "t.png", std::filesystem::file_size(dir / "t.png") / 2);
  try {
    ReadImage(dir / "t.png");
    FAIL() << "truncated file read without error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("t.png"), std::string::npos);
  }
}

TEST(ImageIo, WriteIsAtomicAndLeavesNoTemporaries) {
  testing::TempDir dir;
  const Image im = Ramp(8, 8, 3);
  WriteImage(dir / "a.png", im.view(), {.bits = 16});
  EXPECT_THROW(WriteImage(dir / "a.unknownext", im.view()), InputError);
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.path())) {
    ++files;
    EXPECT_EQ(e.path().filename(), "a.png");
  }
  EXPECT_EQ(files, 1);
}

// ReadImageRowsInto decodes only the rows asked for (the others are not written), with the
// values ReadImageInto gives; the libpng path (8-bit sRGB, 16-bit linear, grey → RGB) agrees
// with OIIO's float decode.
TEST(ImageIo, RowRangeReadsOnlyThoseRowsWithTheFullReadsValues) {
  testing::TempDir dir;
  Image rgb16(13, 11, 3), grey8(13, 11, 1);
  for (std::size_t i = 0; i < rgb16.size(); ++i) rgb16.data()[i] = float((i * 2654435761u) % 65536) / 65535.0f;
  for (std::size_t i = 0; i < grey8.size(); ++i) grey8.data()[i] = float((i * 37) % 256) / 255.0f;
  WriteImage(dir / "c.png", rgb16.view(), {.bits = 16});
  WriteImage(dir / "g.png", grey8.view(), {.bits = 8, .encode = WriteOptions::Encode::kLinear});
  ReadOptions three;
  three.channels = 3;
  for (const char* name : {"c.png", "g.png"}) {
    std::vector<uint16_t> full(13 * 11 * 3), part(13 * 11 * 3, 0xABCD);
    ReadImageInto(dir / name, three, ImageView<uint16_t>(full.data(), 13, 11, 3));
    ReadImageRowsInto(dir / name, three, ImageView<uint16_t>(part.data(), 13, 11, 3), 3, 7);
    const Image ref = ReadImage(dir / name, three);  // OIIO, float
    for (int y = 0; y < 11; ++y)
      for (int i = 0; i < 13 * 3; ++i) {
        const std::size_t at = std::size_t(y) * 13 * 3 + i;
        ASSERT_NEAR(full[at] / 65535.0, ref.data()[at], 0.6 / 65535 + 1e-6) << name << " row " << y << " value " << i;
        if (y >= 3 && y < 7) {
          ASSERT_EQ(part[at], full[at]) << name << " row " << y;
        } else {
          ASSERT_EQ(part[at], 0xABCD) << name << " row " << y << " was written";
        }
      }
  }
}

// 8/16-bit grey and RGB PNGs are written and read by libpng directly, everything else by
// OpenImageIO (loaded on first use): both must give the same numbers. A TIFF (OIIO both
// ways) of the same image is the reference: the integer codes written (rounding of every
// float, including random ones), the floats ReadImage gives for every code, the info.
TEST(ImageIo, DirectPngPathsMatchOpenImageIO) {
  testing::TempDir dir;
  uint32_t state = 12345;
  for (const int bits : {8, 16}) {
    for (const int channels : {1, 3}) {
      Image im(256, 64, channels);
      for (std::size_t i = 0; i < im.size(); ++i) {
        state = state * 1664525u + 1013904223u;
        // Every code of the depth, then random floats in [-0.1, 1.1] (clamped when written).
        im.data()[i] = i < (bits == 8 ? 256u : 16384u) ? float(i) / (bits == 8 ? 255.0f : 65535.0f)
                                                       : float(state >> 8) / float(1 << 24) * 1.2f - 0.1f;
      }
      for (const auto encode : {WriteOptions::Encode::kLinear, WriteOptions::Encode::kSrgb}) {
        const std::string stem = std::to_string(bits) + "_" + std::to_string(channels) +
                                 (encode == WriteOptions::Encode::kSrgb ? "_srgb" : "_lin");
        const WriteOptions wo{.bits = bits, .encode = encode, .metadata = {{"photorig:note", stem}}};
        WriteImage(dir / (stem + ".png"), im.view(), wo);
        WriteImage(dir / (stem + ".tif"), im.view(), wo);
        for (const auto decode :
             {ReadOptions::Decode::kAuto, ReadOptions::Decode::kLinear, ReadOptions::Decode::kSrgb}) {
          ReadOptions ro;
          ro.decode = decode;
          const ImageInfo png_info = ReadImageInfo(dir / (stem + ".png"), ro);
          const ImageInfo tif_info = ReadImageInfo(dir / (stem + ".tif"), ro);
          EXPECT_EQ(png_info.format, "png");
          EXPECT_EQ(png_info.width, tif_info.width);
          EXPECT_EQ(png_info.height, tif_info.height);
          EXPECT_EQ(png_info.channels, tif_info.channels);
          EXPECT_EQ(png_info.bits_per_sample, tif_info.bits_per_sample);
          EXPECT_EQ(png_info.is_float, tif_info.is_float);
          EXPECT_EQ(png_info.transfer, tif_info.transfer) << stem;
          EXPECT_EQ(png_info.metadata.at("photorig:note"), stem);
          for (const int out_channels : {0, 1, 3}) {
            ro.channels = out_channels;
            const Image a = ReadImage(dir / (stem + ".png"), ro);
            const Image b = ReadImage(dir / (stem + ".tif"), ro);
            ASSERT_EQ(a.channels(), b.channels());
            for (std::size_t i = 0; i < a.size(); ++i)
              ASSERT_EQ(a.data()[i], b.data()[i]) << stem << " decode " << int(decode) << " sample " << i;
            const int c = a.channels();
            std::vector<uint16_t> ua(std::size_t(256) * 64 * c), ub(ua.size());
            ReadImageInto(dir / (stem + ".png"), ro, ImageView<uint16_t>(ua.data(), 256, 64, c));
            ReadImageInto(dir / (stem + ".tif"), ro, ImageView<uint16_t>(ub.data(), 256, 64, c));
            ASSERT_EQ(ua, ub) << stem;
          }
          // Each PNG row filter alone (none, sub, up, average, Paeth): the unfiltering of the
          // one-call inflate path against OIIO's TIFF.
          ro.channels = 0;
          std::vector<uint16_t> ref(std::size_t(256) * 64 * channels), got(ref.size());
          ReadImageInto(dir / (stem + ".tif"), ro, ImageView<uint16_t>(ref.data(), 256, 64, channels));
          for (const int filter : {8, 16, 32, 64, 128}) {
            WriteOptions fo = wo;
            fo.metadata["png:filter"] = std::to_string(filter);
            const auto file = dir / (stem + "_f" + std::to_string(filter) + ".png");
            WriteImage(file, im.view(), fo);
            ReadImageInto(file, ro, ImageView<uint16_t>(got.data(), 256, 64, channels));
            ASSERT_EQ(got, ref) << stem << " filter " << filter;
          }
        }
      }
    }
  }
}

// JPEG info comes from libjpeg's header read (without loading OpenImageIO): it must say what
// OIIO says of the same file.
TEST(ImageIo, DirectJpegInfoMatchesOpenImageIO) {
  testing::TempDir dir;
  for (const int channels : {1, 3}) {
    const std::string name = "j" + std::to_string(channels) + ".jpg";
    WriteImage(dir / name, Ramp(37, 21, channels).view(), {.bits = 8});
    const ImageInfo info = ReadImageInfo(dir / name);
    std::string err;
    const auto in = oiio::Get().Open((dir / name).string(), &err);
    ASSERT_TRUE(in) << err;
    EXPECT_EQ(info.format, in->spec().format);
    EXPECT_EQ(info.width, in->spec().width);
    EXPECT_EQ(info.height, in->spec().height);
    EXPECT_EQ(info.channels, in->spec().channels);
    EXPECT_EQ(info.bits_per_sample, in->spec().bits_per_sample);
    EXPECT_FALSE(info.is_float);
    EXPECT_EQ(info.transfer, Transfer::kSrgb);
  }
}

}  // namespace
}  // namespace photorig::core
