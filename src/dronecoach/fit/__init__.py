"""Which world explains the paper? Fit the paper's unstated choices to its Table."""
