# expect key: 
# expect message: the file is empty
