# Batches of capture sets: the manifest, the local runner (steps as photorig child processes)
# and the Slurm job-array client.
photorig_add_library(NAME photorig_batch
  SRCS manifest.cpp runner.cpp slurm.cpp
  PUBLIC_LINK photorig_core nlohmann_json::nlohmann_json
  PRIVATE_LINK yaml-cpp Threads::Threads)
