"""Package data: scenarios/ (JSON) and models/ (trained residuals), installed as ``ewf_env.assets``."""
