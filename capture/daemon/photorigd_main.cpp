// photorigd: the capture daemon. Usage: photorigd --rig RIG --backend hw|replay [options];
// `photorigd --help` lists them. docs/capture.md is the operator's guide.

#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <map>

#include "capture/backend.h"
#include "capture/daemon/protocol.h"
#include "capture/daemon/server.h"
#include "core/error.h"
#include "core/log.h"
#include "rig-config/rig.h"

int main(int argc, char** argv) {
  using namespace photorig;
  CLI::App app{"photorigd: drives the rig's LEDs and camera, writes capture sets, serves photorig capture/leds"};
  std::string rig_arg = rigconfig::kDefaultRigName;
  capture::BackendOptions backend;
  capture::DaemonOptions daemon;
  std::string socket, data_root, recording, led_log, image_format = "png", log_level;
  int frame_timeout_ms = 0;
  int realtime_priority = 10;
  int png_compression = 0;
  std::vector<int64_t> drop_seq, corrupt_seq;
  // --version by hand: CLI11 2.1's version flag is not recognised once option groups exist.
  bool version = false;
  app.add_flag("--version", version, "print the version and exit");
  app.add_option("--rig", rig_arg, "rig description (YAML file or bundled rig name)")->capture_default_str();
  app.add_option("--backend", backend.kind, "hw (libgpiod + V4L2) or replay (fakes replaying a recording)")
      ->transform(CLI::CheckedTransformer(
          std::map<std::string, capture::BackendOptions::Kind>{{"hw", capture::BackendOptions::Kind::kHw},
                                                               {"replay", capture::BackendOptions::Kind::kReplay}},
          CLI::ignore_case))
      ->default_str("replay");
  app.add_option("--socket", socket,
                 "Unix socket path (default $XDG_RUNTIME_DIR/photorig/photorigd.sock or /run/photorig/photorigd.sock)");
  app.add_option("--data-root", data_root,
                 "folder holding the capture sets (default $XDG_DATA_HOME/photorig/captures)");
  app.add_option("--image-format", image_format, "frame files: png, tiff (16-bit) or exr")
      ->check(CLI::IsMember({"png", "tiff", "exr"}))
      ->capture_default_str();
  app.add_option("--frame-timeout-ms", frame_timeout_ms, "longest wait for one frame (0: from the frame rate)");
  app.add_option("--png-compression", png_compression, "zlib level of PNG frames, 0 (fastest) to 9")
      ->check(CLI::Range(0, 9))
      ->capture_default_str();
  app.add_option(
         "--realtime-priority", realtime_priority,
         "SCHED_FIFO priority of the capture thread during a capture (0: normal; needs CAP_SYS_NICE or LimitRTPRIO)")
      ->check(CLI::Range(0, 99))
      ->capture_default_str();
  app.add_option("--buffers", backend.buffer_count, "V4L2 mmap buffers")->capture_default_str();
  auto* replay = app.add_option_group("replay", "--backend replay: the recording and injected faults");
  replay->add_option("--recording", recording,
                     "recording folder (the simulator's OUT/recording); default: synthesised from the rig");
  replay->add_option("--replay-fps", backend.replay.fps, "replay frame rate (default: the recording's)");
  replay->add_option("--latency-frames", backend.replay.latency_frames,
                     "frames after a switch that still show the old state");
  replay->add_option("--led-log", led_log, "append every fake GPIO line change to this JSON-lines file");
  replay->add_option("--drop-every", backend.replay.drop_every, "drop every Nth frame");
  replay->add_option("--drop-seq", drop_seq, "drop these sequence numbers");
  replay->add_option("--corrupt-seq", corrupt_seq, "deliver these sequence numbers flagged as corrupt");
  replay->add_option("--stall-at", backend.replay.stall_at_sequence,
                     "no frame for --stall-ms before this sequence number");
  replay->add_option("--stall-ms", backend.replay.stall_ms, "length of the stall, ms");
  replay->add_option("--unplug-at", backend.replay.unplug_at_sequence,
                     "the camera vanishes (ENODEV) at this sequence number");
  replay->add_option("--synth-width", backend.replay.synth.width, "synthesised recording width (default: the rig's)");
  replay->add_option("--synth-height", backend.replay.synth.height,
                     "synthesised recording height (default: the rig's)");
  replay->add_option("--inject-disk-full-after", daemon.writer.fail_after_frames,
                     "frame writes from the Nth on fail with ENOSPC (fault injection)");
  replay->add_flag("--inject-disk-full-json", daemon.writer.fail_json_too,
                   "with --inject-disk-full-after: capture.json writes fail too (a disk really full)");
  app.add_option("--log-level", log_level, "debug, info, warning or error");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (version) {
    std::printf("photorigd 0.1.0\n");
    return 0;
  }
  if (log_level == "debug") core::SetLogLevel(core::LogLevel::kDebug);
  if (log_level == "info") core::SetLogLevel(core::LogLevel::kInfo);
  if (log_level == "warning") core::SetLogLevel(core::LogLevel::kWarning);
  if (log_level == "error") core::SetLogLevel(core::LogLevel::kError);

  try {
    const rigconfig::Rig rig = rigconfig::LoadRigOrBundled(rig_arg);
    backend.replay.recording = recording;
    backend.replay.led_log = led_log;
    backend.replay.drop_sequences.insert(drop_seq.begin(), drop_seq.end());
    backend.replay.corrupt_sequences.insert(corrupt_seq.begin(), corrupt_seq.end());
    daemon.socket_path = socket;
    daemon.data_root = data_root;
    daemon.sequencer = capture::SequencerOptionsFromRig(rig);
    daemon.sequencer.frame_timeout = std::chrono::milliseconds(frame_timeout_ms);
    daemon.sequencer.realtime_priority = realtime_priority;
    daemon.writer.image_format = image_format;
    daemon.writer.png_compression = png_compression;
    capture::Daemon::InstallSignalHandlers();
    capture::Backend devices(rig, backend);  // LEDs requested and switched off here
    capture::Daemon server(rig, &devices, daemon);
    return server.Run();  // LEDs off again as devices and server go out of scope
  } catch (const core::InputError& e) {
    PHOTORIG_LOG(kError) << e.what();  // timestamped, or the journal's error priority
    return 2;
  } catch (const std::exception& e) {
    PHOTORIG_LOG(kError) << e.what();
    return 1;
  }
}
