# Sourced by the Makefile recipes: point the asset lookup at a local mirror when one sits beside the checkout.
if [ -z "${DEXGYS_ASSET_DIR:-}" ] && [ -d "$(pwd)/../shared/assets/hands" ]; then
  export DEXGYS_ASSET_DIR="$(cd ../shared/assets && pwd)"
fi
