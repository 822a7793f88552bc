uniwm_idl_library(uniwm_idl IDLS Tokens.idl)
