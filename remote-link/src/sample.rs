//! A Zenoh sample checked against the type its key carries: the encoding's schema names the
//! type (compared without allocating), the payload has its size.

use crate::wire::{Refused, Wire, read};
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;

/// A subscriber on `key` that hands each sample of type `T` to `take`, and says why to `refuse`
/// of any other: in Zenoh's thread, as the samples come (no hand-off to ours).
pub fn subscribe<T: Wire + Send + Sync + 'static>(
    session: &zenoh::Session,
    key: String,
    take: impl Fn(T) + Send + Sync + 'static,
    refuse: impl Fn(Refused) + Send + Sync + 'static,
) -> anyhow::Result<Subscriber<()>> {
    let expect = Expect::<T>::new();
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| match expect.message(&sample) {
            Ok(message) => take(message),
            Err(refused) => refuse(refused),
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the subscriber on {key}: {e}"))
}

/// The encoding a key's samples must have, made once.
pub struct Expect<T: Wire> {
    encoding: Encoding,
    _type: std::marker::PhantomData<T>,
}

impl<T: Wire> Expect<T> {
    pub fn new() -> Expect<T> {
        Expect { encoding: crate::session::encoding(T::TYPE_NAME), _type: std::marker::PhantomData }
    }

    /// The sample's message, or why it was refused (the allocation of the refusal's text only
    /// on that path).
    pub fn message(&self, sample: &Sample) -> Result<T, Refused> {
        if sample.encoding() != &self.encoding {
            let got = sample.encoding().to_string();
            let got = got.strip_prefix("application/octet-stream;").map_or(got.clone(), str::to_string);
            return Err(Refused::WrongType { expected: T::TYPE_NAME, got });
        }
        // One contiguous slice (what a small put arrives as) is borrowed, not copied.
        read::<T>(&sample.payload().to_bytes())
    }
}

impl<T: Wire> Default for Expect<T> {
    fn default() -> Self {
        Self::new()
    }
}
