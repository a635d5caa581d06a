"""Independent generator of blind (simulation, recording) test cases for `jamrig reconcile`; API in blind_cases."""
