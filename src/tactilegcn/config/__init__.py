"""Configuration: typed views of params.yaml and conf/, parameter checks, `a..b` ranges,
composing conf/ into params.yaml."""
