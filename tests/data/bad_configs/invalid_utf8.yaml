# expect key: 
# expect message: cannot read the file
name: ÿþ
