# Regression check of baroins over a set of flight logs: simulate (or fetch) logs, run
# `baroins batch` with thresholds, publish the JUnit report and keep the results.
#
# Exit codes of `baroins batch`: 0 all logs passed; 1 a check failed (--max-rms,
# --max-rejected-share, --nis-band); 3 some log could not be processed.  Either fails the
# job; the report and the artifact are published regardless (if: always()).
name: baroins batch

on:
  push:
  pull_request:
  workflow_dispatch:
    inputs:
      logs_url:
        description: "Optional URL of a .tar.gz of flight logs to add to the batch"
        required: false

permissions:
  contents: read
  checks: write          # the JUnit reporter publishes a check run
  pull-requests: write   # ... and comments on pull requests

jobs:
  batch:
    runs-on: ubuntu-latest
    timeout-minutes: 30
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip

      - name: Install baroins
        run: |
          python -m pip install --upgrade pip
          python -m pip install .

      - name: Simulate flight logs with known truth
        run: |
          mkdir -p logs/sim
          for seed in 1 2 3 4; do
            for fmt in bin tlog ulg csv; do
              baroins simulate -o logs/sim/copter_s${seed}.${fmt} --profile copter --duration 120 --seed ${seed}
            done
          done

      - name: Fetch recorded logs (optional)
        if: ${{ github.event.inputs.logs_url != '' && github.event.inputs.logs_url != null }}
        run: |
          mkdir -p logs/fetched
          curl --fail --location --silent --show-error "${{ github.event.inputs.logs_url }}" \
            | tar -xz -C logs/fetched

      # Results of earlier runs: logs whose content, config and baroins version are unchanged
      # are not redone (their manifests are current).
      - name: Restore earlier results
        uses: actions/cache@v4
        with:
          path: results
          key: baroins-batch-${{ hashFiles('logs/**', 'configs/**', 'pyproject.toml') }}
          restore-keys: baroins-batch-

      - name: Run the batch
        run: |
          paths="logs/"
          if [ -d sample_logs ]; then paths="$paths sample_logs/"; fi
          baroins batch $paths -o results/ --junit results/junit.xml \
            --max-rms 3.0 --max-rejected-share 0.05 --jobs 2

      - name: Publish the JUnit report
        if: always()
        uses: mikepenz/action-junit-report@v4
        with:
          report_paths: results/junit.xml
          check_name: baroins batch
          detailed_summary: true
          include_passed: true

      - name: Keep the results
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: baroins-batch-results
          path: |
            results/summary.csv
            results/summary.json
            results/junit.xml
            results/*/summary.json
          if-no-files-found: warn
