// Image cues of one frame (Sec. 5): an edge map with gradient orientation and
// a foreground mask, plus the per-frame tables that make the likelihood cheap
// (padded edge map, per-row prefix sums of the foreground). Everything here is
// computed once per frame; the likelihood kernels only read an Observation.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <opencv2/video/background_segm.hpp>
#include <vector>

namespace handtrack {

// Parameters of the per-frame image processing. Defaults suit 320x240 webcam
// frames of a hand at arm's length.
struct CueConfig {
  // Edges: Gaussian blur, then Sobel, then Canny on those same gradients (so
  // the orientation belongs to exactly the gradient Canny thresholded).
  double blur_sigma_px = 1.0;  // 0 disables the blur
  double canny_low = 50.0;     // hysteresis thresholds on |∇I| (L2 norm of Sobel, grey levels)
  double canny_high = 150.0;
  int sobel_aperture = 3;  // 3, 5 or 7
  bool canny_l2 = true;    // L2 gradient norm (false: L1, OpenCV's default)

  // Foreground clean-up: opening removes specks, closing fills small holes.
  // Elliptical structuring element of this diameter; 0 disables clean-up.
  int morph_kernel_px = 5;
  int morph_open_iterations = 1;
  int morph_close_iterations = 2;

  // Skin classification: a pixel is skin if log P(c|skin) - log P(c|bg) > this.
  double skin_threshold_llr = 0.0;

  // Border added around the edge map so that normal searches of in-image
  // samples need no bounds checks (searches longer than this still work, on
  // a slower bounds-checked path).
  int search_pad_px = 32;
};

// Throws std::invalid_argument naming the bad field.
void validate(const CueConfig& config);

// Opening then closing of a 0/1 mask in place, as configured.
void clean_mask(cv::Mat& mask01, const CueConfig& config);

// Skin colour as a log-likelihood ratio table over (Cr, Cb) bins of YCrCb.
// Class invariant: table() is bins x bins CV_32F, row = Cr bin, col = Cb bin,
// each bin covering 256 / bins chroma levels; all entries finite.
class SkinModel {
 public:
  // The built-in default: the classic skin box Cr in [133, 173], Cb in
  // [77, 127] (Chai & Ngan 1999) as a histogram prior against a uniform
  // background. bins must divide 256.
  explicit SkinModel(int bins = 32);

  // A model from a saved table (bins x bins, float32, finite).
  static SkinModel from_table(const cv::Mat& llr_table);

  // Learns from a labelled image: pixels with mask != 0 are skin, == 0 are
  // background; pixels with valid == 0 are ignored (valid may be empty).
  // Each class histogram is smoothed with a Gaussian of smoothing_bins, then
  // mixed with the default prior: P = (1 - prior_weight) P_data + prior_weight
  // P_prior, so colours unseen in the training image fall back on the prior.
  void learn(const cv::Mat& bgr, const cv::Mat& mask, const cv::Mat& valid = cv::Mat(),
             double smoothing_bins = 1.0, double prior_weight = 0.05);

  // Per-pixel log-likelihood ratio, CV_32F, same size as bgr.
  cv::Mat log_likelihood_ratio(const cv::Mat& bgr) const;
  // 0/1 CV_8U skin mask (llr > config.skin_threshold_llr), cleaned up.
  cv::Mat classify(const cv::Mat& bgr, const CueConfig& config) const;

  const cv::Mat& table() const { return llr_; }
  int bins() const { return llr_.rows; }

 private:
  cv::Mat llr_;
};

// Foreground by background subtraction: either a fixed background image
// (a pixel is foreground if any channel differs by more than a threshold) or
// OpenCV's MOG2, which learns the background as frames are fed in order.
class BackgroundSubtractor {
 public:
  static BackgroundSubtractor from_image(const cv::Mat& background_bgr, double threshold = 30.0);
  // history in frames; var_threshold on the squared Mahalanobis distance;
  // learning_rate < 0 lets OpenCV choose 1 / min(frames seen, history).
  static BackgroundSubtractor mog2(int history = 200, double var_threshold = 16.0,
                                   bool detect_shadows = false, double learning_rate = -1.0);

  // 0/1 CV_8U foreground of this frame, cleaned up. MOG2 also updates its
  // model, so call it once per frame, in order. Shadows are background.
  cv::Mat apply(const cv::Mat& bgr, const CueConfig& config);

  bool is_mog2() const { return static_cast<bool>(mog2_); }

 private:
  cv::Mat background_;  // static mode
  double threshold_ = 30.0;
  std::shared_ptr<cv::BackgroundSubtractorMOG2> mog2_;
  double learning_rate_ = -1.0;
};

class EdgeTable;  // edge_table.hpp

// The edge tables built for one observation (edge_table.hpp), on first use.
struct EdgeTableCache {
  std::mutex mutex;
  std::vector<std::shared_ptr<const EdgeTable>> tables;
};

// Everything the likelihood needs from one frame, computed once. Immutable
// after construction, so many threads may evaluate against it at once.
// Class invariant: all maps are width x height (the padded ones have
// pad_px more on every side, zero there); row_prefix has height x (width + 1)
// entries with row_prefix[y * (width + 1) + x] = Σ_{x' < x} foreground(y, x').
struct Observation {
  int width = 0, height = 0, pad_px = 0;
  bool has_orientation = false;  // false: grad_unit is zero (gated search finds nothing)
  cv::Mat edges_padded;          // CV_8U 0/1, (height + 2 pad) x (width + 2 pad)
  cv::Mat grad_unit_padded;      // CV_32FC2 unit image gradient (gx, gy) at edge pixels, else 0
  cv::Mat foreground;            // CV_8U 0/1, height x width
  std::vector<int32_t> row_prefix;
  int64_t foreground_count = 0;
  // The area the relative silhouette term measures the XOR against (px);
  // 0 = |F|. A tracker can set the hand's expected area here, so that
  // skin-coloured clutter in F does not weaken the term (Likelihood).
  double reference_area_px = 0.0;
  // Distinct for every observation built by from_frame / from_maps (copies
  // share it); 0 for one assembled by hand. Keys per-observation caches
  // (EdgeSumMemo): the maps must not change once built.
  uint64_t id = 0;
  // The id of the edge maps: the observation's own id, kept by
  // with_foreground (same edges, another foreground). Keys what depends on
  // the edges alone (EdgeTable).
  uint64_t edges_id = 0;
  // Tables derived from the edge maps on first use, shared by copies and by
  // with_foreground (edge_table()).
  std::shared_ptr<EdgeTableCache> edge_tables = std::make_shared<EdgeTableCache>();

  // Edge map from the frame (blur, Sobel, Canny); the foreground is given
  // (nonzero = foreground), e.g. from SkinModel::classify or a background
  // subtractor, and used as is.
  static Observation from_frame(const cv::Mat& bgr, const cv::Mat& foreground,
                                const CueConfig& config);
  // Same, classifying the foreground with a skin model.
  static Observation from_frame(const cv::Mat& bgr, const SkinModel& skin, const CueConfig& config);
  // From precomputed maps (tests, other detectors): edges and foreground
  // nonzero = set; orientation_rad (CV_32F, may be empty) is the gradient
  // direction atan2(gy, gx) at each pixel, only read where edges are set.
  static Observation from_maps(const cv::Mat& edges, const cv::Mat& foreground,
                               const cv::Mat& orientation_rad = cv::Mat(), int pad_px = 32);

  // The same edges, orientation and edge tables (shared, not copied) with
  // another foreground (nonzero = foreground, width x height): e.g. the
  // frame's foreground cut to a band around an estimate. A new id;
  // reference_area_px 0 (the new |F|).
  Observation with_foreground(const cv::Mat& foreground) const;

  cv::Mat edges() const;            // CV_8U 0/1 view into edges_padded (no copy)
  cv::Mat orientation_rad() const;  // CV_32F atan2(gy, gx) at edges, 0 elsewhere (new)
  const int32_t* prefix_row(int y) const { return row_prefix.data() + size_t(y) * (width + 1); }
};

}  // namespace handtrack
