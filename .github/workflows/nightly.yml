# Nightly simulated-DPU regression: the closed loop against the simulated DPU over the pty
# serial link and the CAN path (campaigns/nightly.yaml), compared with thresholds and the
# stored baseline; the job fails (non-zero exit) on a regression. Also runs the slow tests,
# including the headless-Chromium page test, and keeps its screenshot as an artifact.
name: nightly
on:
  schedule:
    - cron: "17 2 * * *"
  workflow_dispatch: {}

jobs:
  nightly:
    runs-on: ubuntu-latest
    timeout-minutes: 90
    container: python:3.11-bookworm  # Debian's chromium + chromium-driver, as tested
    services:
      postgres:
        image: postgres:15
        env:
          POSTGRES_HOST_AUTH_METHOD: trust
        options: >-
          --health-cmd "pg_isready -U postgres" --health-interval 5s --health-retries 10
    env:
      LIBGL_ALWAYS_SOFTWARE: "1"
      COMET_HIL_ARTIFACTS: ${{ github.workspace }}/artifacts
      COMET_HIL_TEST_PG_HOST: postgres
    steps:
      - uses: actions/checkout@v4
      - name: System packages (Mesa for headless GL, Chromium for the page test)
        run: |
          apt-get update
          apt-get install -y libegl1 libgl1-mesa-dri chromium chromium-driver
      - name: Install
        run: pip install -e ".[test,service,ray]"
      # The history database (campaigns + their nightly metrics with the commit) is carried
      # from night to night in the Actions cache: each run restores the latest and saves anew.
      - uses: actions/cache@v4
        with:
          path: runs/history
          key: nightly-history-${{ github.run_id }}
          restore-keys: nightly-history-
      - name: Nightly campaign (simulated DPU, serial + CAN)
        run: |
          mkdir -p runs/history
          git config --global --add safe.directory "$GITHUB_WORKSPACE"
          comet-hil campaign campaigns/nightly.yaml --out runs/nightly \
            --db "sqlite:///$PWD/runs/history/nightly.db" --record-history
      - name: Slow tests (browser, restart, Ray)
        if: always()
        run: python -m pytest -m slow -q
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: nightly-${{ github.run_id }}
          path: |
            artifacts/
            runs/nightly/**/report.html
            runs/nightly/**/report.json
            runs/history/nightly.db
