# Sourced: make_sets PHOTORIG DIR N — N simulated capture sets DIR/s1..sN (arc-8 rig, no
# recording, seeds 1..N, materials cycling through textured, glossy, matte).
make_sets() {
  local photorig=$1 dir=$2 n=$3 i
  local materials=(textured glossy matte)
  mkdir -p "$dir"
  for i in $(seq 1 "$n"); do
    "$photorig" simulate arc-8 -o "$dir/sim$i" --no-recording --seed "$i" --board-views 6 \
      --material "${materials[$(((i - 1) % 3))]}" --threads 1 > /dev/null
    mv "$dir/sim$i/capture" "$dir/s$i"
    rm -rf "$dir/sim$i"
  done
}
