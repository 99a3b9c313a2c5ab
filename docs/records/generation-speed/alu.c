#include <stdio.h>
#include <stdlib.h>
#include <stdint.h>
int main(int argc,char**argv){ long n=atol(argv[1]); uint64_t x=1,y=3; for(long i=0;i<n;i++){ x=x*6364136223846793005ULL+1442695040888963407ULL; y^=x>>17; y*=0x9E3779B97F4A7C15ULL;} printf("%llu\n",(unsigned long long)(x^y)); }
