"""Reports: the design report and the matplotlib views."""
