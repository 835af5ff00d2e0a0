#pragma once
// Internal to photorig_calibration (included by .cpp files only): conversions between our
// types and OpenCV's. Never include this from a public header.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <vector>

#include "core/calibration_file.h"

namespace photorig::calibration::internal {

inline std::vector<cv::Point2f> ToCv2f(const std::vector<Eigen::Vector2d>& v) {
  std::vector<cv::Point2f> o;
  o.reserve(v.size());
  for (const auto& p : v) o.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()));
  return o;
}
inline std::vector<cv::Point3f> ToCv3f(const std::vector<Eigen::Vector3d>& v) {
  std::vector<cv::Point3f> o;
  o.reserve(v.size());
  for (const auto& p : v)
    o.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
  return o;
}
inline std::vector<cv::Point2d> ToCv2d(const std::vector<Eigen::Vector2d>& v) {
  std::vector<cv::Point2d> o;
  o.reserve(v.size());
  for (const auto& p : v) o.emplace_back(p.x(), p.y());
  return o;
}
inline std::vector<cv::Point3d> ToCv3d(const std::vector<Eigen::Vector3d>& v) {
  std::vector<cv::Point3d> o;
  o.reserve(v.size());
  for (const auto& p : v) o.emplace_back(p.x(), p.y(), p.z());
  return o;
}

inline cv::Mat CameraMatrix(const core::CameraIntrinsics& in) {
  cv::Mat k = cv::Mat::eye(3, 3, CV_64F);
  k.at<double>(0, 0) = in.fx;
  k.at<double>(1, 1) = in.fy;
  k.at<double>(0, 2) = in.cx;
  k.at<double>(1, 2) = in.cy;
  return k;
}
inline cv::Mat DistCoeffs(const core::CameraIntrinsics& in) {
  cv::Mat d = cv::Mat::zeros(1, std::max<int>(5, static_cast<int>(in.distortion.size())), CV_64F);
  for (std::size_t i = 0; i < in.distortion.size(); ++i) d.at<double>(0, static_cast<int>(i)) = in.distortion[i];
  return d;
}

inline Eigen::Isometry3d PoseFromRt(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat r;
  cv::Rodrigues(rvec, r);
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) t.linear()(i, j) = r.at<double>(i, j);
    t.translation()(i) = tvec.at<double>(i);
  }
  return t;
}

}  // namespace photorig::calibration::internal
