# Google Benchmark kernels, one per hot stage.
