"""Running our scenarios: the workspace (shipped scenarios found by name, our FMUs in ./fmus,
built on first use), one run and the paper's six (run, reproduce), their metrics, figures and
figure files, and the command handlers of running (run, inspect, export-ssp, reproduce,
scenarios, plot)."""
