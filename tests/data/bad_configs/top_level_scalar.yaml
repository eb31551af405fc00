# expect key: 
# expect message: expected a mapping of config keys; got str
just a string
