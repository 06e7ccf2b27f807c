"""Episodes run and scored: metrics, result files, parallel and Ray execution, tables, the benchmark."""
