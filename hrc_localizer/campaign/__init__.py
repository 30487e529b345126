"""Monte-Carlo safety campaigns: thousands of randomised headless runs on Dask, their per-run results kept
as JSON lines (an interrupted campaign resumes), violation probabilities with confidence bounds, and the
worst runs re-made with a full recording (docs/campaign.md).

    plan      which runs: scenario x run index x method, each run's parameters drawn from its seed
    worker    one run on a Dask worker: the drawn world simulated, run headless, a compact result row
    results   the JSON-lines store (append per run, resume)
    stats     Clopper-Pearson bounds
    report    DIR/report.md and its plots
    verify    stored runs re-made with this build and compared (does the campaign speak for this code?)
"""
