#include <stdio.h>
#include <stdlib.h>
#include <stdint.h>
#include <string.h>
int main(int argc,char**argv){ long n=atol(argv[1]); size_t sz=(size_t)atol(argv[2]); char*a=malloc(sz),*b=malloc(sz); memset(a,1,sz); uint64_t s=0; for(long i=0;i<n;i++){ memcpy(b,a,sz); a[i%sz]^=b[(i*7)%sz]; s+=b[i%sz];} printf("%llu\n",(unsigned long long)s); }
